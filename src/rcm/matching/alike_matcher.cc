#include "rcm/matching/alike_matcher.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "rcm/io/image.h"
#include "rcm/matching/image_set_matcher.h"
#include "rcm/matching/rcm_matcher.h"
#include "rcm/model/alike.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

// One image's keypoints (caller pixels) and descriptors ([N, dim], CPU).
struct AlikeFeatures {
  std::vector<Point2f> keypoints;
  torch::Tensor descriptors;
};

// RGB [1, 3, H, W] in [0, 1], resized to the long side when asked; the
// scales map its pixels back to the caller's.
NetworkImage PrepareAlikeImage(const cv::Mat& image, int resize_long_side,
                               const torch::Device& device, const char* which) {
  RCM_CHECK(!image.empty(), "ALIKE matcher: ", which, " is empty");
  cv::Mat bgr = ToBgr(image);
  NetworkImage out;
  if (resize_long_side > 0) {
    const double s = static_cast<double>(resize_long_side) / std::max(bgr.cols, bgr.rows);
    const cv::Size size(std::max(1, static_cast<int>(std::lround(bgr.cols * s))),
                        std::max(1, static_cast<int>(std::lround(bgr.rows * s))));
    if (size != bgr.size()) {
      cv::Mat resized;
      cv::resize(bgr, resized, size, 0, 0, s < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
      out.scale_x = static_cast<double>(bgr.cols) / size.width;
      out.scale_y = static_cast<double>(bgr.rows) / size.height;
      bgr = resized;
    }
  }
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);  // a new, continuous matrix
  out.valid_height = rgb.rows;
  out.valid_width = rgb.cols;
  out.tensor = torch::from_blob(rgb.data, {1, rgb.rows, rgb.cols, 3}, torch::kUInt8)
                   .permute({0, 3, 1, 2})
                   .to(torch::kFloat32)
                   .div_(255.0)
                   .contiguous()
                   .to(device);
  return out;
}

// The network, the detector settings and the device, shared by both matchers.
class AlikeExtractor {
 public:
  explicit AlikeExtractor(const MatcherOptions& options)
      : options_(options), device_(ParseDevice(options.device)) {
    RCM_CHECK(IsAlike(options.method), "the ALIKE matcher runs alike-n or alike-l, not ",
              MatcherMethodName(options.method));
    RCM_CHECK(!options.weights.empty(), "no weights file given for ",
              MatcherMethodName(options.method));
    options_.Check();
    if (options.threads > 0) torch::set_num_threads(options.threads);
    detector_.max_keypoints = options.max_features;
    detector_.Check();
    model_ =
        LoadAlike(options.weights, device_, ParseAlikeVariant(MatcherMethodName(options.method)));
    if (device_.is_cpu()) model_->UseChannelsLast();
  }

  AlikeFeatures Extract(const cv::Mat& image, const char* which) const {
    torch::InferenceMode guard;
    const NetworkImage input = PrepareAlikeImage(image, options_.resize_long_side, device_, which);
    const AlikeOutput out = model_->Forward(input.tensor);
    const AlikeKeypoints k = DetectAlikeKeypoints(out, detector_)[0];
    AlikeFeatures f;
    f.keypoints = ToCallerPoints(k.keypoints, input);
    f.descriptors = k.descriptors.to(torch::kCPU).contiguous();
    return f;
  }

  const MatcherOptions& options() const { return options_; }
  std::string Name() const { return MatcherMethodName(options_.method); }

 private:
  MatcherOptions options_;
  torch::Device device_;
  AlikeKeypointOptions detector_;
  Alike model_{nullptr};
};

Matches MatchAlikeFeatures(const AlikeFeatures& f0, const AlikeFeatures& f1) {
  Matches m;
  m.source_keypoints = f0.keypoints;
  const MutualMatches mutual = MutualNearestNeighbours(f0.descriptors, f1.descriptors);
  for (std::size_t k = 0; k < mutual.index0.size(); ++k) {
    m.points0.push_back(f0.keypoints[mutual.index0[k]]);
    m.points1.push_back(f1.keypoints[mutual.index1[k]]);
    m.confidence.push_back(std::clamp(mutual.similarity[k], 0.f, 1.f));
  }
  return m;
}

class AlikeMatcher : public Matcher {
 public:
  explicit AlikeMatcher(const MatcherOptions& options) : extractor_(options) {}
  Matches Match(const cv::Mat& image0, const cv::Mat& image1) override {
    return MatchAlikeFeatures(extractor_.Extract(image0, "image 0"),
                              extractor_.Extract(image1, "image 1"));
  }
  std::string Name() const override { return extractor_.Name(); }

 private:
  AlikeExtractor extractor_;
};

// Features once per image (LRU), mutual nearest neighbours per pair.
class AlikeImageSetMatcher : public FeatureSetMatcher<AlikeFeatures> {
 public:
  AlikeImageSetMatcher(std::vector<std::string> paths, const ImageSetMatcherOptions& options)
      : FeatureSetMatcher(std::move(paths), options), extractor_(options.matcher) {}
  std::string Name() const override { return extractor_.Name(); }

 private:
  Described Describe(const std::string& path) override {
    const cv::Mat image = ReadColorImage(path);
    return {extractor_.Extract(image, path.c_str()), image.size()};
  }
  Matches MatchDescribed(const AlikeFeatures& a, const AlikeFeatures& b) override {
    return MatchAlikeFeatures(a, b);
  }
  std::vector<Point2f> Positions(const AlikeFeatures& f) override { return f.keypoints; }

  AlikeExtractor extractor_;
};

}  // namespace

MutualMatches MutualNearestNeighbours(const torch::Tensor& desc0, const torch::Tensor& desc1) {
  RCM_CHECK(desc0.dim() == 2 && desc1.dim() == 2 && desc0.size(1) == desc1.size(1),
            "descriptors must be [N0, D] and [N1, D], got ", desc0.sizes(), " and ", desc1.sizes());
  MutualMatches out;
  if (desc0.size(0) == 0 || desc1.size(0) == 0) return out;
  torch::NoGradGuard no_grad;
  const auto sim = desc0.matmul(desc1.t().to(desc0.device(), desc0.scalar_type()));
  const auto nn01 = sim.argmax(1), nn10 = sim.argmax(0);  // first maximum on ties
  const auto i = (nn10.index_select(0, nn01) == torch::arange(desc0.size(0), nn01.options()))
                     .nonzero()
                     .squeeze(1);
  const auto j = nn01.index_select(0, i);
  const auto s = sim.index({i, j}).to(torch::kCPU, torch::kFloat32).contiguous();
  const auto i_cpu = i.to(torch::kCPU).contiguous(), j_cpu = j.to(torch::kCPU).contiguous();
  out.index0.assign(i_cpu.data_ptr<int64_t>(), i_cpu.data_ptr<int64_t>() + i_cpu.numel());
  out.index1.assign(j_cpu.data_ptr<int64_t>(), j_cpu.data_ptr<int64_t>() + j_cpu.numel());
  out.similarity.assign(s.data_ptr<float>(), s.data_ptr<float>() + s.numel());
  return out;
}

std::unique_ptr<Matcher> CreateAlikeMatcher(const MatcherOptions& options) {
  return std::make_unique<AlikeMatcher>(options);
}

std::unique_ptr<ImageSetMatcher> CreateAlikeImageSetMatcher(const std::vector<std::string>& paths,
                                                            const ImageSetMatcherOptions& options) {
  options.Check();
  return std::make_unique<AlikeImageSetMatcher>(paths, options);
}

}  // namespace rcm
