// Test helpers for the eval suites: a matcher that returns given matches, and
// synthetic images.
#pragma once

#include <functional>
#include <random>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "rcm/matching/matcher.h"

namespace rcm::testing {

// Returns whatever `fn` makes of the two images; counts its calls.
class FakeMatcher : public Matcher {
 public:
  using Fn = std::function<Matches(const cv::Mat&, const cv::Mat&)>;
  explicit FakeMatcher(Fn fn) : fn_(std::move(fn)) {}
  Matches Match(const cv::Mat& image0, const cv::Mat& image1) override {
    ++calls;
    return fn_(image0, image1);
  }
  std::string Name() const override { return "fake"; }
  int calls = 0;

 private:
  Fn fn_;
};

// A random grey image (seeded).
inline cv::Mat NoiseImage(int width, int height, unsigned seed) {
  cv::Mat image(height, width, CV_8UC1);
  cv::RNG rng(seed);
  rng.fill(image, cv::RNG::UNIFORM, 0, 256);
  return image;
}

inline void WritePng(const std::string& path, const cv::Mat& image) {
  cv::imwrite(path, image);
}

}  // namespace rcm::testing
