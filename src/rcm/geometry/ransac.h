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
  // Seed of OpenCV's RNG (cv::setRNGSeed is called with it before each
  // estimation), so that repeated runs give the same model.
  int seed = 0;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

namespace internal {
// The OpenCV method flag (cv::RANSAC or cv::USAC_MAGSAC).
int OpenCvMethodFlag(RobustMethod method);
}  // namespace internal

}  // namespace rcm
