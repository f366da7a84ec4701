// Helpers of the serve tests: encoded test images and matchers whose
// output and timing the test controls.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "rcm/matching/matcher.h"

namespace rcm::testing {

// A textured grey image (blurred noise, seeded) that SIFT finds keypoints in.
inline cv::Mat TexturedImage(int width, int height, int seed) {
  cv::Mat noise(height, width, CV_8UC1);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::Mat image;
  cv::GaussianBlur(noise, image, cv::Size(0, 0), 2.0);
  cv::normalize(image, image, 0, 255, cv::NORM_MINMAX);
  return image;
}

inline std::vector<std::uint8_t> EncodePng(const cv::Mat& image) {
  std::vector<std::uint8_t> bytes;
  cv::imencode(".png", image, bytes);
  return bytes;
}

// A PNG whose header claims width x height (the rest is a 4x4 image's).
inline std::vector<std::uint8_t> PngClaiming(int width, int height) {
  std::vector<std::uint8_t> b = EncodePng(cv::Mat(4, 4, CV_8UC1, cv::Scalar(7)));
  // IHDR's width and height are bytes 16..23, big-endian.
  for (int i = 0; i < 4; ++i) {
    b[16 + i] = static_cast<std::uint8_t>(width >> (24 - 8 * i));
    b[20 + i] = static_cast<std::uint8_t>(height >> (24 - 8 * i));
  }
  return b;
}

// A matcher that answers matches shifted by (dx, dy) plus `outliers` wrong
// ones; while `gate` is closed, Match() waits for it (a request held
// running, to fill the queue).
struct FakeMatcherControl {
  float dx = 10.f;
  float dy = 5.f;
  int inliers = 40;
  int outliers = 10;
  std::atomic<int> created{0};
  std::atomic<int> running{0};
  std::mutex mutex;
  std::condition_variable cv;
  bool open = true;

  void Close() {
    std::lock_guard<std::mutex> lock(mutex);
    open = false;
  }
  void Open() {
    {
      std::lock_guard<std::mutex> lock(mutex);
      open = true;
    }
    cv.notify_all();
  }
};

class FakeMatcher : public Matcher {
 public:
  FakeMatcher(FakeMatcherControl* control, MatcherOptions options)
      : control_(control), options_(std::move(options)) {
    ++control_->created;
  }
  Matches Match(const cv::Mat& image0, const cv::Mat&) override {
    ++control_->running;
    {
      std::unique_lock<std::mutex> lock(control_->mutex);
      control_->cv.wait(lock, [&] { return control_->open; });
    }
    --control_->running;
    Matches m;
    cv::RNG rng(1);
    const int n = control_->inliers + control_->outliers;
    for (int i = 0; i < n; ++i) {
      const Point2f p{rng.uniform(0.f, image0.cols - 1.f), rng.uniform(0.f, image0.rows - 1.f)};
      Point2f q{p.x + control_->dx, p.y + control_->dy};
      if (i >= control_->inliers) q = {rng.uniform(0.f, 500.f), rng.uniform(0.f, 500.f)};
      m.points0.push_back(p);
      m.points1.push_back(q);
      m.confidence.push_back(0.5f);
      m.source_keypoints.push_back(p);
    }
    return m;
  }
  std::string Name() const override { return MatcherMethodName(options_.method); }

 private:
  FakeMatcherControl* control_;
  MatcherOptions options_;
};

inline std::function<std::unique_ptr<Matcher>(const MatcherOptions&)> FakeFactory(
    FakeMatcherControl* control) {
  return [control](const MatcherOptions& o) -> std::unique_ptr<Matcher> {
    return std::make_unique<FakeMatcher>(control, o);
  };
}

}  // namespace rcm::testing
