#include "rcm/matching/match_refinement.h"

#include <cmath>

#include <opencv2/video/tracking.hpp>

#include "rcm/util/check.h"

namespace rcm {

void MatchRefinementOptions::Check() const {
  RCM_CHECK(window >= 5 && window % 2 == 1, "refinement window must be odd and >= 5, got ",
            window);
  RCM_CHECK(pyramid_levels >= 0 && pyramid_levels <= 8,
            "refinement pyramid levels must be in [0, 8], got ", pyramid_levels);
  RCM_CHECK(max_shift > 0 && std::isfinite(max_shift), "refinement max shift must be > 0, got ",
            max_shift);
  RCM_CHECK(max_back_error > 0 && std::isfinite(max_back_error),
            "refinement max back error must be > 0, got ", max_back_error);
}

MatchRefinementResult RefineMatches(const cv::Mat& image0, const cv::Mat& image1,
                                    const std::vector<Point2f>& points0,
                                    const std::vector<Point2f>& start1,
                                    const MatchRefinementOptions& options) {
  options.Check();
  RCM_CHECK(!image0.empty() && !image1.empty(), "match refinement needs two images");
  RCM_CHECK(image0.type() == CV_8UC1 && image1.type() == CV_8UC1,
            "match refinement needs 8-bit grey images");
  RCM_CHECK(points0.size() == start1.size(), "match refinement: ", points0.size(),
            " first points but ", start1.size(), " second points");
  MatchRefinementResult result;
  result.points1 = start1;
  result.refined.assign(start1.size(), false);
  std::vector<int> index;
  std::vector<cv::Point2f> p0, p1;
  for (size_t k = 0; k < points0.size(); ++k) {
    const Point2f& a = points0[k];
    const Point2f& b = start1[k];
    if (!std::isfinite(a.x) || !std::isfinite(a.y) || !std::isfinite(b.x) ||
        !std::isfinite(b.y)) {
      continue;
    }
    index.push_back(static_cast<int>(k));
    p0.emplace_back(a.x, a.y);
    p1.emplace_back(b.x, b.y);
  }
  if (index.empty()) return result;
  const cv::Size window(options.window, options.window);
  const cv::TermCriteria stop(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
  std::vector<uchar> ok, back_ok;
  std::vector<float> error, back_error;
  const std::vector<cv::Point2f> start = p1;
  cv::calcOpticalFlowPyrLK(image0, image1, p0, p1, ok, error, window, options.pyramid_levels,
                           stop, cv::OPTFLOW_USE_INITIAL_FLOW);
  std::vector<cv::Point2f> back = p0;
  cv::calcOpticalFlowPyrLK(image1, image0, p1, back, back_ok, back_error, window,
                           options.pyramid_levels, stop, cv::OPTFLOW_USE_INITIAL_FLOW);
  const double max_shift2 = options.max_shift * options.max_shift;
  const double max_back2 = options.max_back_error * options.max_back_error;
  for (size_t i = 0; i < index.size(); ++i) {
    if (!ok[i] || !back_ok[i]) continue;
    const cv::Point2f shift = p1[i] - start[i];
    const cv::Point2f miss = back[i] - p0[i];
    if (shift.dot(shift) > max_shift2 || miss.dot(miss) > max_back2) continue;
    const int k = index[i];
    result.points1[k] = {p1[i].x, p1[i].y};
    result.refined[k] = true;
    ++result.num_refined;
  }
  return result;
}

}  // namespace rcm
