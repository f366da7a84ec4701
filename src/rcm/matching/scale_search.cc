#include "rcm/matching/scale_search.h"

#include <cmath>
#include <sstream>
#include <utility>

#include "rcm/matching/multi_pass.h"
#include "rcm/util/check.h"

namespace rcm {

void ScaleSearchOptions::Check() const {
  for (double f : factors) {
    RCM_CHECK(std::isfinite(f) && f > 1.0, "scale search factors must be > 1, got ", f);
  }
  RCM_CHECK(std::isfinite(inlier_threshold) && inlier_threshold > 0,
            "scale search inlier threshold must be > 0, got ", inlier_threshold);
  RCM_CHECK(below_matches >= 0, "scale search below_matches must be >= 0, got ", below_matches);
  RCM_CHECK(below_matches == 0 || !factors.empty(), "scale search below_matches ",
            "(--scale-search-below ", below_matches,
            ") gates the scale search, which is off: give factors too (--scale-search 2,4)");
  RCM_CHECK(resize_long_side == 0 || resize_long_side >= 32,
            "scale search resize_long_side must be 0 or >= 32, got ", resize_long_side);
}

std::vector<double> ParseScaleFactors(const std::string& value) {
  if (value == "none") return {};
  const std::string usage =
      "--scale-search takes 'none' or factors > 1 separated by commas (e.g. 2,4), got '" + value +
      "'";
  if (value.empty() || value.back() == ',') RCM_THROW(usage);
  std::vector<double> out;
  std::stringstream in(value);
  for (std::string item; std::getline(in, item, ',');) {
    char* end = nullptr;
    const double f = std::strtod(item.c_str(), &end);
    if (item.empty() || end != item.c_str() + item.size() || !std::isfinite(f) || !(f > 1.0)) {
      RCM_THROW(usage);
    }
    out.push_back(f);
  }
  return out;
}

Matches MatchWithScaleSearch(Matcher& matcher, const cv::Mat& image0, const cv::Mat& image1,
                             const ScaleSearchOptions& options,
                             std::vector<ScaleSearchTry>* tries) {
  options.Check();
  RCM_CHECK(!image0.empty() && !image1.empty(), "scale search: an image is empty");
  if (options.resize_long_side > 0) {
    // Resize here, search on the resized images, map the answer back.
    double sx0 = 1, sy0 = 1, sx1 = 1, sy1 = 1;
    const cv::Mat r0 =
        ResizeByFactor(image0, LongSideFactor(image0, options.resize_long_side), &sx0, &sy0);
    const cv::Mat r1 =
        ResizeByFactor(image1, LongSideFactor(image1, options.resize_long_side), &sx1, &sy1);
    ScaleSearchOptions inner = options;
    inner.resize_long_side = 0;
    Matches m = MatchWithScaleSearch(matcher, r0, r1, inner, tries);
    MapMatchesBack(m, sx0, sy0, sx1, sy1);
    return m;
  }
  Matches best = matcher.Match(image0, image1);
  if (tries != nullptr) tries->clear();
  if (options.factors.empty()) return best;
  if (options.below_matches > 0 && static_cast<int>(best.size()) >= options.below_matches) {
    if (tries != nullptr) tries->push_back({1.0, 0, static_cast<int>(best.size()), -1});
    return best;
  }
  int best_inliers = EpipolarInliers(best, options.inlier_threshold);
  if (tries != nullptr) {
    tries->push_back({1.0, 0, static_cast<int>(best.size()), best_inliers});
  }
  // RCM's switcher names the larger-scale image (its source); a matcher
  // without one shrinks each image in turn.
  const std::vector<int> shrink =
      options.shrink_source_only ? std::vector<int>{best.switched ? 1 : 0} : std::vector<int>{0, 1};
  for (const int image : shrink) {
    for (const double factor : options.factors) {
      double sx = 1, sy = 1;
      const cv::Mat small = ResizeByFactor(image == 0 ? image0 : image1, factor, &sx, &sy);
      Matches m = image == 0 ? matcher.Match(small, image1) : matcher.Match(image0, small);
      MapPointsBack(image == 0 ? m.points0 : m.points1, sx, sy);
      if ((image == 0) != m.switched) MapPointsBack(m.source_keypoints, sx, sy);
      const int inliers = EpipolarInliers(m, options.inlier_threshold);
      if (tries != nullptr) {
        tries->push_back({factor, image, static_cast<int>(m.size()), inliers});
      }
      if (inliers > best_inliers) {
        best_inliers = inliers;
        best = std::move(m);
      }
    }
  }
  return best;
}

std::unique_ptr<Matcher> CreateScaleSearchMatcher(std::unique_ptr<Matcher> inner,
                                                  ScaleSearchOptions options) {
  options.Check();
  return std::make_unique<MultiPassMatcher>(
      std::move(inner), [options](Matcher& m, const cv::Mat& image0, const cv::Mat& image1) {
        return MatchWithScaleSearch(m, image0, image1, options);
      },
      "scale search");
}

}  // namespace rcm
