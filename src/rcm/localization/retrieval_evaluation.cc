#include "rcm/localization/retrieval_evaluation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <set>

#include "rcm/io/image.h"
#include "rcm/sfm/colmap_model.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

void RetrievalEvaluationOptions::Check() const {
  retrieval.Check();
  RCM_CHECK(neighbours >= 1, "neighbours must be >= 1, got ", neighbours);
  RCM_CHECK(!ks.empty(), "no K to report");
  for (const int k : ks) RCM_CHECK(k >= 1, "each K must be >= 1, got ", k);
}

RetrievalEvaluation EvaluateRetrieval(const fs::path& cameras, const fs::path& images,
                                      const RetrievalEvaluationOptions& options) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const std::vector<GroundTruthCamera> cams = ReadGroundTruthCameras(cameras);
  const int n = static_cast<int>(cams.size());
  RCM_CHECK(n > options.neighbours, cameras.string(), " has ", n, " cameras: too few for ",
            options.neighbours, " neighbours per query");
  std::vector<RetrievalFeatures> features;
  std::vector<Vec3> axes;
  for (const auto& c : cams) {
    const fs::path photo = images / c.name;
    std::error_code ec;
    RCM_CHECK(fs::is_regular_file(photo, ec), "photo ", photo.string(), " (camera ", c.name,
              " of ", cameras.string(), ") does not exist");
    features.push_back(ComputeRetrievalFeatures(ReadGrayImage(photo.string()), options.retrieval));
    axes.push_back(c.pose.R[2]);  // the optical axis in the world: R's third row
  }
  RetrievalEvaluation e;
  e.descriptor = options.retrieval.descriptor;
  e.images = n;
  e.neighbours = options.neighbours;
  std::vector<double> sums(options.ks.size(), 0.0);
  for (int q = 0; q < n; ++q) {
    std::vector<int> others;
    std::vector<RetrievalFeatures> map;
    for (int i = 0; i < n; ++i) {
      if (i != q) others.push_back(i), map.push_back(features[i]);
    }
    std::vector<double> angle(others.size());
    for (size_t j = 0; j < others.size(); ++j) {
      const Vec3& a = axes[q];
      const Vec3& b = axes[others[j]];
      const double dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
      angle[j] = std::acos(std::clamp(dot, -1.0, 1.0));
    }
    std::vector<int> by_angle(others.size());
    std::iota(by_angle.begin(), by_angle.end(), 0);
    std::stable_sort(by_angle.begin(), by_angle.end(),
                     [&](int a, int b) { return angle[a] < angle[b]; });
    const std::set<int> wanted(by_angle.begin(), by_angle.begin() + options.neighbours);
    const ImageRetrieval retrieval(map, options.retrieval);
    const std::vector<int> ranked = retrieval.Nearest(features[q], 0);
    for (size_t k = 0; k < options.ks.size(); ++k) {
      const int K = std::min(options.ks[k], n - 1);
      int found = 0;
      for (int r = 0; r < K; ++r) found += wanted.count(ranked[r]);
      sums[k] += static_cast<double>(found) / options.neighbours;
    }
  }
  for (size_t k = 0; k < options.ks.size(); ++k) {
    e.recall.emplace_back(std::min(options.ks[k], n - 1), sums[k] / n);
  }
  e.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return e;
}

}  // namespace rcm
