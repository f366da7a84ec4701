#include "rcm/geometry/ransac.h"

#include <cmath>

#include <opencv2/calib3d.hpp>

#include "rcm/util/check.h"

namespace rcm {

RobustMethod ParseRobustMethod(const std::string& name) {
  if (name == "ransac") return RobustMethod::kRansac;
  if (name == "magsac" || name == "magsac++") return RobustMethod::kMagsac;
  RCM_THROW("unknown robust estimator '", name, "' (expected ransac or magsac)");
}

std::string RobustMethodName(RobustMethod method) {
  switch (method) {
    case RobustMethod::kRansac:
      return "ransac";
    case RobustMethod::kMagsac:
      return "magsac";
  }
  RCM_THROW("invalid RobustMethod value ", static_cast<int>(method));
}

void RansacOptions::Check() const {
  RCM_CHECK(method == RobustMethod::kRansac || method == RobustMethod::kMagsac,
            "RansacOptions.method is not a RobustMethod");
  RCM_CHECK(std::isfinite(threshold) && threshold > 0, "RansacOptions.threshold must be > 0, got ",
            threshold);
  RCM_CHECK(confidence > 0 && confidence < 1, "RansacOptions.confidence must be in (0, 1), got ",
            confidence);
  RCM_CHECK(max_iterations > 0, "RansacOptions.max_iterations must be > 0, got ", max_iterations);
  RCM_CHECK(seed >= 0, "RansacOptions.seed must be >= 0, got ", seed);
}

namespace internal {
int OpenCvMethodFlag(RobustMethod method) {
  return method == RobustMethod::kMagsac ? cv::USAC_MAGSAC : cv::RANSAC;
}
}  // namespace internal

}  // namespace rcm
