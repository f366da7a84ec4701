// Which map images a query is matched with when no pairs file says so: the
// K most similar by a global descriptor. The descriptor is a "tiny image"
// (Torralba et al., PAMI 2008): the grey photo reduced to 32×24 by area
// averaging, less its mean, of unit length; similarity is the dot product.
// Cheap and without weights; docs/localization.md measures its recall
// against matching every map image.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

namespace rcm {

// Throws rcm::Error on an empty image.
std::vector<float> TinyImageDescriptor(const cv::Mat& image);

// Indices of the `k` descriptors of `database` most similar to `query`, best
// first (ties to the lower index); all of them, so ordered, when k <= 0 or
// k >= database.size().
std::vector<int> RetrieveNearest(const std::vector<float>& query,
                                 const std::vector<std::vector<float>>& database, int k);

}  // namespace rcm
