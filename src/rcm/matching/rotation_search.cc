#include "rcm/matching/rotation_search.h"

#include <cmath>
#include <utility>

#include <opencv2/core.hpp>

#include "rcm/matching/multi_pass.h"
#include "rcm/util/check.h"

namespace rcm {

void RotationSearchOptions::Check() const {
  RCM_CHECK(below_inliers >= 0, "rotation search below_inliers (--rotation-search-below) must be ",
            ">= 0 (0: off), got ", below_inliers);
  for (int k : quarter_turns) {
    RCM_CHECK(k >= 1 && k <= 3, "rotation search quarter turns must be 1, 2 or 3, got ", k);
  }
  RCM_CHECK(std::isfinite(inlier_threshold) && inlier_threshold > 0,
            "rotation search inlier threshold must be > 0, got ", inlier_threshold);
  RCM_CHECK(std::isfinite(min_gain) && min_gain >= 1.0,
            "rotation search min_gain must be >= 1, got ", min_gain);
}

cv::Mat TurnQuarterTurns(const cv::Mat& image, int quarter_turns) {
  RCM_CHECK(quarter_turns >= 0 && quarter_turns <= 3, "quarter turns must be 0..3, got ",
            quarter_turns);
  if (quarter_turns == 0) return image;
  cv::Mat out;
  cv::rotate(image, out,
             quarter_turns == 1   ? cv::ROTATE_90_COUNTERCLOCKWISE
             : quarter_turns == 2 ? cv::ROTATE_180
                                  : cv::ROTATE_90_CLOCKWISE);
  return out;
}

void MapPointsFromTurned(std::vector<Point2f>& points, int quarter_turns, int width, int height) {
  RCM_CHECK(quarter_turns >= 0 && quarter_turns <= 3, "quarter turns must be 0..3, got ",
            quarter_turns);
  const float w1 = static_cast<float>(width - 1), h1 = static_cast<float>(height - 1);
  for (Point2f& p : points) {
    const Point2f t = p;
    switch (quarter_turns) {
      case 1:  // (x, y) -> (y, w - 1 - x)
        p = {w1 - t.y, t.x};
        break;
      case 2:  // (x, y) -> (w - 1 - x, h - 1 - y)
        p = {w1 - t.x, h1 - t.y};
        break;
      case 3:  // (x, y) -> (h - 1 - y, x)
        p = {t.y, h1 - t.x};
        break;
      default:
        break;
    }
  }
}

Matches MatchWithRotationSearch(Matcher& matcher, const cv::Mat& image0, const cv::Mat& image1,
                                const RotationSearchOptions& options,
                                std::vector<RotationSearchTry>* tries) {
  options.Check();
  RCM_CHECK(!image0.empty() && !image1.empty(), "rotation search: an image is empty");
  if (tries != nullptr) tries->clear();
  Matches plain = matcher.Match(image0, image1);
  if (options.below_inliers == 0) return plain;
  const int plain_inliers = EpipolarInliers(plain, options.inlier_threshold);
  if (tries != nullptr) tries->push_back({0, static_cast<int>(plain.size()), plain_inliers});
  if (plain_inliers >= options.below_inliers) return plain;
  Matches best;
  int best_inliers = -1;
  for (const int k : options.quarter_turns) {
    Matches m = matcher.Match(image0, TurnQuarterTurns(image1, k));
    MapPointsFromTurned(m.points1, k, image1.cols, image1.rows);
    if (m.switched) MapPointsFromTurned(m.source_keypoints, k, image1.cols, image1.rows);
    m.quarter_turns = k;
    const int inliers = EpipolarInliers(m, options.inlier_threshold);
    if (tries != nullptr) tries->push_back({k, static_cast<int>(m.size()), inliers});
    if (inliers > best_inliers) {
      best_inliers = inliers;
      best = std::move(m);
    }
  }
  // A turn must pass the gate the plain pass failed, as well as beat it: on
  // the rule's scale set (models/MODEL_CARD.md) wrong turns won with 15-40
  // inliers that a fundamental matrix found among ~100 wrong matches, 1.5x a
  // plain pass's near nothing; the right turns of sideways photos (lund,
  // cyprus) reach 57-500.
  if (best_inliers >= options.below_inliers && best_inliers > options.min_gain * plain_inliers) {
    return best;
  }
  return plain;
}

std::unique_ptr<Matcher> CreateRotationSearchMatcher(std::unique_ptr<Matcher> inner,
                                                     RotationSearchOptions options) {
  options.Check();
  return std::make_unique<MultiPassMatcher>(
      std::move(inner), [options](Matcher& m, const cv::Mat& image0, const cv::Mat& image1) {
        return MatchWithRotationSearch(m, image0, image1, options);
      },
      "rotation search");
}

}  // namespace rcm
