#include "rcm/localization/retrieval.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "rcm/localization/retrieval_evaluation.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;
using testing::ExpectError;

// A random scene of blobs and bars (SIFT finds features in it), and a view
// of it: the crop at (dx, dy) of a larger scene, resized to 320x240.
cv::Mat Scene(uint64_t seed) {
  cv::Mat s(480, 640, CV_8U, cv::Scalar(128));
  cv::RNG rng(seed);
  for (int i = 0; i < 300; ++i) {
    const cv::Point c(rng.uniform(0, 640), rng.uniform(0, 480));
    if (i % 2) {
      cv::circle(s, c, rng.uniform(3, 18), cv::Scalar(rng.uniform(0, 256)), cv::FILLED);
    } else {
      cv::rectangle(s, c, c + cv::Point(rng.uniform(4, 30), rng.uniform(4, 30)),
                    cv::Scalar(rng.uniform(0, 256)), cv::FILLED);
    }
  }
  return s;
}
cv::Mat View(const cv::Mat& scene, int dx, int dy) {
  cv::Mat v;
  cv::resize(scene(cv::Rect(dx, dy, 560, 420)), v, cv::Size(320, 240), 0, 0, cv::INTER_AREA);
  return v;
}

TEST(VladRetrieval, FindsTheViewsOfTheSameSceneFirst) {
  const cv::Mat a = Scene(1), b = Scene(2), c = Scene(3);
  RetrievalOptions o;
  o.clusters = 8;
  // The map: two views of each scene; the query: a third view of scene b.
  std::vector<RetrievalFeatures> map;
  for (const cv::Mat* s : {&a, &b, &c}) {
    map.push_back(ComputeRetrievalFeatures(View(*s, 0, 0), o));
    map.push_back(ComputeRetrievalFeatures(View(*s, 80, 60), o));
  }
  for (const auto& f : map) EXPECT_GT(f.local.rows, 50);
  const ImageRetrieval retrieval(map, o);
  ASSERT_EQ(retrieval.size(), 6);
  const std::vector<int> best = retrieval.Nearest(ComputeRetrievalFeatures(View(b, 40, 30), o), 2);
  EXPECT_EQ(std::vector<int>(best.begin(), best.end()).size(), 2u);
  EXPECT_TRUE((best == std::vector<int>{2, 3}) || (best == std::vector<int>{3, 2}))
      << best[0] << " " << best[1];
  // Seeded: the same vocabulary and order again.
  EXPECT_EQ(ImageRetrieval(map, o).Nearest(ComputeRetrievalFeatures(View(b, 40, 30), o), 0),
            retrieval.Nearest(ComputeRetrievalFeatures(View(b, 40, 30), o), 0));
}

TEST(VladRetrieval, PhotosWithoutFeaturesAndMixedDescriptors) {
  RetrievalOptions o;
  const cv::Mat flat(240, 320, CV_8U, cv::Scalar(90));
  const RetrievalFeatures none = ComputeRetrievalFeatures(flat, o);
  EXPECT_EQ(none.local.rows, 0);
  // No features anywhere: no vocabulary, every map image ties (index order).
  const ImageRetrieval empty({none, none}, o);
  EXPECT_EQ(empty.Nearest(none, 0), (std::vector<int>{0, 1}));
  RetrievalOptions tiny;
  tiny.descriptor = "tiny";
  const RetrievalFeatures t = ComputeRetrievalFeatures(flat, tiny);
  ExpectError([&] { ImageRetrieval({t}, o); }, "map image 0's features are not vlad features");
  ExpectError([&] { empty.Nearest(t, 1); }, "the query's features are not vlad features");
  ExpectError([&] { ComputeRetrievalFeatures(cv::Mat(), o); }, "empty image");
  o.descriptor = "netvlad";
  ExpectError([&] { o.Check(); }, "retrieval descriptor must be vlad or tiny, got 'netvlad'");
  o = {};
  o.clusters = 0;
  ExpectError([&] { o.Check(); }, "clusters must be >= 1");
}

TEST(RetrievalEvaluation, EntryP10NeighboursAndMissingPhotos) {
  RCM_REQUIRE_SHARED_DIR();
  const fs::path scene = testing::SharedDir() / "data" / "sfm" / "entry-P10";
  RetrievalEvaluationOptions o;
  o.neighbours = 2;
  o.ks = {2, 9, 20};
  const RetrievalEvaluation e = EvaluateRetrieval(scene / "cameras.txt", scene / "images", o);
  EXPECT_EQ(e.images, 10);
  ASSERT_EQ(e.recall.size(), 3u);
  EXPECT_EQ(e.recall[1], std::make_pair(9, 1.0));  // every other view retrieved
  EXPECT_EQ(e.recall[2], std::make_pair(9, 1.0));  // K capped at the map's size
  // A view's two neighbours along the facade: mostly found among two.
  EXPECT_GT(e.recall[0].second, 0.5);
  const fs::path dir = testing::TempDir("retrieval_eval");
  fs::create_directories(dir / "images");
  std::ofstream(dir / "cameras.txt")
      << "a.png 64 48 50 50 32 24 1 0 0 0 0 0 0\nb.png 64 48 50 50 32 24 1 0 0 0 1 0 0\n";
  o.neighbours = 1;
  ExpectError([&] { EvaluateRetrieval(dir / "cameras.txt", dir / "images", o); },
              "a.png (camera a.png of");
  o.neighbours = 2;
  ExpectError([&] { EvaluateRetrieval(dir / "cameras.txt", dir / "images", o); },
              "has 2 cameras: too few for 2 neighbours");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace rcm
