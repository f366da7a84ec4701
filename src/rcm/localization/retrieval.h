// Which map images a query is matched with when no pairs file says so: the
// K most similar by a global descriptor of the whole photo.
//   vlad  VLAD (Jégou et al., CVPR 2010) of RootSIFT features (Arandjelović
//         and Zisserman, CVPR 2012): each feature's residual to its nearest
//         of `clusters` centres, summed per centre, each sum of unit length
//         (intra-normalisation), signed square roots, unit length. The
//         vocabulary is k-means++ over the map images' own features (seeded),
//         so no weights ship and any map has one.
//   tiny  a "tiny image" (Torralba et al., PAMI 2008): the grey photo reduced
//         to 32×24 by area averaging, less its mean, of unit length.
// Similarity is the dot product. On buddha's 67 views vlad finds 58 % of a
// query's 5 nearest views by pose among its 5 retrieved (tiny: 26 %), 82 %
// among 20 (tiny: 55 %): docs/localization.md, `rcm eval retrieval`.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace rcm {

struct RetrievalOptions {
  // vlad or tiny.
  std::string descriptor = "vlad";
  // vlad: vocabulary centres, SIFT features per photo, and the long side the
  // photo is reduced to first (px; smaller photos are kept as they are).
  int clusters = 32;
  int max_features = 1000;
  int long_side = 640;
  // vlad: at most this many map features train the vocabulary (a seeded
  // sample), and the k-means seed.
  int max_training_features = 20000;
  uint64_t seed = 0;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

// What one photo contributes: its RootSIFT features (vlad, CV_32F, one row
// each; possibly none) or its tiny image.
struct RetrievalFeatures {
  cv::Mat local;
  std::vector<float> tiny;
};

// Throws rcm::Error on an empty image or bad options.
RetrievalFeatures ComputeRetrievalFeatures(const cv::Mat& image, const RetrievalOptions& options);

// The map side: a vocabulary from the map's features (vlad) and one global
// descriptor per map image.
class ImageRetrieval {
 public:
  // Throws rcm::Error on bad options or features computed with another
  // descriptor.
  ImageRetrieval(const std::vector<RetrievalFeatures>& map, const RetrievalOptions& options);
  // Map images most like the query, best first (RetrieveNearest's order).
  std::vector<int> Nearest(const RetrievalFeatures& query, int k) const;
  int size() const { return static_cast<int>(database_.size()); }

 private:
  std::vector<float> Describe(const RetrievalFeatures& features) const;

  RetrievalOptions options_;
  cv::Mat centres_;  // vlad: clusters x 128, CV_32F
  std::vector<std::vector<float>> database_;
};

// Throws rcm::Error on an empty image.
std::vector<float> TinyImageDescriptor(const cv::Mat& image);

// Indices of the `k` descriptors of `database` most similar to `query`, best
// first (ties to the lower index); all of them, so ordered, when k <= 0 or
// k >= database.size().
std::vector<int> RetrieveNearest(const std::vector<float>& query,
                                 const std::vector<std::vector<float>>& database, int k);

}  // namespace rcm
