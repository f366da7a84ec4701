// Settings shared by the robust estimators (homography, fundamental and
// essential matrices): which OpenCV estimator, its threshold, confidence,
// iteration cap and seed.
#pragma once

#include <string>

namespace rcm {

enum class RobustMethod {
  kRansac,  // vanilla RANSAC (Fischler & Bolles, CACM 1981): cv::RANSAC, the paper's choice
  kMagsac,  // MAGSAC++ (Barath et al., CVPR 2020): cv::USAC_MAGSAC
};

// "ransac" or "magsac" (also "magsac++"); throws rcm::Error on anything else.
RobustMethod ParseRobustMethod(const std::string& name);
std::string RobustMethodName(RobustMethod method);

struct RansacOptions {
  // Estimator.
  RobustMethod method = RobustMethod::kRansac;
  // Inlier threshold in pixels (each estimator documents what it is applied to).
  double threshold = 3.0;
  // Desired confidence that a clean sample was drawn, in (0, 1).
  double confidence = 0.995;
  // Most iterations.
  int max_iterations = 2000;
  // Seed of the estimation; the same seed gives the same model. OpenCV 4's
  // RANSAC and USAC draw their samples from a fixed internal seed (they ignore
  // cv::setRNGSeed), so the seed acts on the input instead:
  //   0      the correspondences go to OpenCV in the order given (the same
  //          result as a plain cv::find* call on them);
  //   k > 0  they are first shuffled by a permutation drawn from
  //          std::mt19937(k), which changes RANSAC's samples: run several
  //          seeds to measure RANSAC noise.
  // cv::setRNGSeed(seed) is called before each estimation as well.
  int seed = 0;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

namespace internal {
// The OpenCV method flag (cv::RANSAC or cv::USAC_MAGSAC).
int OpenCvMethodFlag(RobustMethod method);
}  // namespace internal

}  // namespace rcm
