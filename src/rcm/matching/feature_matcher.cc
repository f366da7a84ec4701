#include "rcm/matching/feature_matcher.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <tuple>
#include <vector>

#include "rcm/io/image.h"
#include "rcm/matching/image_set_matcher.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

constexpr int kMinImageSide = 8;

struct Features {
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;  // one row per keypoint
};

cv::Ptr<cv::Feature2D> CreateDetector(const MatcherOptions& options) {
  switch (options.method) {
    case MatcherMethod::kSift:
      return cv::SIFT::create(options.max_features);
    case MatcherMethod::kOrb:
      return cv::ORB::create(options.max_features);
    case MatcherMethod::kAkaze:
      return cv::AKAZE::create();
    default:
      RCM_THROW("the feature matcher runs sift, orb or akaze, not ",
                MatcherMethodName(options.method));
  }
}

int DescriptorNorm(MatcherMethod method) {
  return method == MatcherMethod::kSift ? cv::NORM_L2 : cv::NORM_HAMMING;
}

// Orders keypoints (and their descriptor rows) by a total key, so that the
// output does not depend on the order OpenCV's threads produced them in.
void SortFeatures(Features* f) {
  std::vector<int> order(f->keypoints.size());
  std::iota(order.begin(), order.end(), 0);
  const auto key = [&](int i) {
    const cv::KeyPoint& k = f->keypoints[i];
    return std::make_tuple(-k.response, k.pt.y, k.pt.x, k.size, k.angle, k.octave, i);
  };
  std::sort(order.begin(), order.end(), [&](int a, int b) { return key(a) < key(b); });
  std::vector<cv::KeyPoint> keypoints(order.size());
  cv::Mat descriptors(f->descriptors.rows, f->descriptors.cols, f->descriptors.type());
  for (std::size_t i = 0; i < order.size(); ++i) {
    keypoints[i] = f->keypoints[order[i]];
    f->descriptors.row(order[i]).copyTo(descriptors.row(static_cast<int>(i)));
  }
  f->keypoints = std::move(keypoints);
  f->descriptors = descriptors;
}

// Detects on the grey image, resized to the long side when asked; keypoint
// coordinates are mapped back to the given image's pixels.
Features Detect(const cv::Mat& image, const char* which, cv::Feature2D& detector,
                const MatcherOptions& options) {
  RCM_CHECK(!image.empty(), "feature matcher: ", which, " is empty");
  const cv::Mat gray = ToGray(image);
  cv::Mat input = gray;
  double sx = 1.0, sy = 1.0;
  if (options.resize_long_side > 0) {
    const int long_side = std::max(gray.cols, gray.rows);
    const double scale = static_cast<double>(options.resize_long_side) / long_side;
    const cv::Size size(std::max(1, static_cast<int>(std::lround(gray.cols * scale))),
                        std::max(1, static_cast<int>(std::lround(gray.rows * scale))));
    if (size != gray.size()) {
      cv::resize(gray, input, size, 0, 0, scale < 1.0 ? cv::INTER_AREA : cv::INTER_LINEAR);
      sx = static_cast<double>(size.width) / gray.cols;
      sy = static_cast<double>(size.height) / gray.rows;
    }
  }
  // OpenCV's ORB and AKAZE throw on 1-pixel-wide images; nothing this small
  // holds a feature anyway.
  if (std::min(input.cols, input.rows) < kMinImageSide) return Features{};
  Features f;
  try {
    detector.detectAndCompute(input, cv::noArray(), f.keypoints, f.descriptors);
  } catch (const cv::Exception& e) {
    RCM_THROW("feature matcher: ", MatcherMethodName(options.method), " failed on ", which, " (",
              gray.cols, "x", gray.rows, "): ", e.what());
  }
  if (f.descriptors.empty() || f.keypoints.empty()) return Features{};
  RCM_CHECK(f.descriptors.rows == static_cast<int>(f.keypoints.size()),
            "feature matcher: ", f.keypoints.size(), " keypoints but ", f.descriptors.rows,
            " descriptors");
  if (sx != 1.0 || sy != 1.0) {  // pixel centres: x = (x' + 0.5) / s - 0.5
    for (cv::KeyPoint& k : f.keypoints) {
      k.pt.x = static_cast<float>((k.pt.x + 0.5) / sx - 0.5);
      k.pt.y = static_cast<float>((k.pt.y + 0.5) / sy - 0.5);
    }
  }
  SortFeatures(&f);
  return f;
}

class FeatureMatcher : public Matcher {
 public:
  explicit FeatureMatcher(const MatcherOptions& options) : options_(options) {
    options_.Check();
    CreateDetector(options_);  // refuses a method that is not ours
  }
  Matches Match(const cv::Mat& image0, const cv::Mat& image1) override {
    return MatchFeatures(image0, image1, options_);
  }
  std::string Name() const override { return MatcherMethodName(options_.method); }

 private:
  MatcherOptions options_;
};

}  // namespace

namespace {

// The ratio-test matching of two images' features (MatchFeatures' second half).
Matches MatchDetected(const Features& f0, const Features& f1, const MatcherOptions& options) {
  Matches matches;
  matches.source_keypoints.reserve(f0.keypoints.size());
  for (const cv::KeyPoint& k : f0.keypoints) matches.source_keypoints.push_back({k.pt.x, k.pt.y});
  if (f0.keypoints.empty() || f1.keypoints.empty()) return matches;

  std::vector<std::vector<cv::DMatch>> knn;
  cv::BFMatcher matcher(DescriptorNorm(options.method), /*crossCheck=*/false);
  try {
    matcher.knnMatch(f0.descriptors, f1.descriptors, knn, 2);
  } catch (const cv::Exception& e) {
    RCM_THROW("feature matcher: brute-force matching failed: ", e.what());
  }
  for (const std::vector<cv::DMatch>& m : knn) {
    if (m.size() < 2) continue;  // one candidate: the ratio test cannot pass
    const float d1 = m[0].distance, d2 = m[1].distance;
    if (!(d1 < options.ratio * d2)) continue;
    const cv::Point2f& p0 = f0.keypoints[m[0].queryIdx].pt;
    const cv::Point2f& p1 = f1.keypoints[m[0].trainIdx].pt;
    matches.points0.push_back({p0.x, p0.y});
    matches.points1.push_back({p1.x, p1.y});
    matches.confidence.push_back(std::clamp(1.f - d1 / d2, 0.f, 1.f));
  }
  return matches;
}

// Features once per image, the ratio test per pair.
class FeatureImageSetMatcher : public FeatureSetMatcher<Features> {
 public:
  FeatureImageSetMatcher(std::vector<std::string> paths, const ImageSetMatcherOptions& options)
      : FeatureSetMatcher(std::move(paths), options), detector_(CreateDetector(options.matcher)) {}
  std::string Name() const override { return MatcherMethodName(options().matcher.method); }

 private:
  Described Describe(const std::string& path) override {
    const cv::Mat image = ReadGrayImage(path);
    return {Detect(image, path.c_str(), *detector_, options().matcher), image.size()};
  }
  Matches MatchDescribed(const Features& a, const Features& b) override {
    return MatchDetected(a, b, options().matcher);
  }
  std::vector<Point2f> Positions(const Features& f) override {
    std::vector<Point2f> out;
    for (const cv::KeyPoint& k : f.keypoints) out.push_back({k.pt.x, k.pt.y});
    return out;
  }

  cv::Ptr<cv::Feature2D> detector_;
};

}  // namespace

Matches MatchFeatures(const cv::Mat& image0, const cv::Mat& image1, const MatcherOptions& options) {
  options.Check();
  cv::Ptr<cv::Feature2D> detector = CreateDetector(options);
  const Features f0 = Detect(image0, "image 0", *detector, options);
  const Features f1 = Detect(image1, "image 1", *detector, options);
  return MatchDetected(f0, f1, options);
}

std::unique_ptr<Matcher> CreateFeatureMatcher(const MatcherOptions& options) {
  return std::make_unique<FeatureMatcher>(options);
}

std::unique_ptr<ImageSetMatcher> CreateFeatureImageSetMatcher(
    const std::vector<std::string>& paths, const ImageSetMatcherOptions& options) {
  options.matcher.Check();
  return std::make_unique<FeatureImageSetMatcher>(paths, options);
}

}  // namespace rcm
