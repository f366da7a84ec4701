#include "rcm/matching/rcm_matcher.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "rcm/io/image.h"
#include "rcm/model/rcm_model.h"
#include "rcm/util/check.h"

namespace rcm {

NetworkImage PrepareImage(const cv::Mat& image, int stride, int resize_long_side,
                          const torch::Device& device) {
  RCM_CHECK(!image.empty(), "empty image");
  RCM_CHECK(image.rows >= stride && image.cols >= stride, "image of ", image.cols, "x", image.rows,
            " is smaller than the coarse stride ", stride);
  cv::Mat gray = ToGray(image);
  NetworkImage out;
  if (resize_long_side > 0) {
    const double s = static_cast<double>(resize_long_side) / std::max(gray.rows, gray.cols);
    auto side = [&](int n) {
      return std::max(stride, static_cast<int>(std::lround(n * s / stride)) * stride);
    };
    const int w = side(gray.cols), h = side(gray.rows);
    if (w != gray.cols || h != gray.rows) {
      cv::Mat resized;
      cv::resize(gray, resized, cv::Size(w, h), 0, 0, s < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
      out.scale_x = static_cast<double>(gray.cols) / w;
      out.scale_y = static_cast<double>(gray.rows) / h;
      gray = resized;
    }
  }
  out.valid_height = gray.rows;
  out.valid_width = gray.cols;
  const int ph = (stride - gray.rows % stride) % stride;
  const int pw = (stride - gray.cols % stride) % stride;
  if (ph > 0 || pw > 0) {
    cv::copyMakeBorder(gray, gray, 0, ph, 0, pw, cv::BORDER_CONSTANT, cv::Scalar(0));
  }
  if (!gray.isContinuous()) gray = gray.clone();
  out.tensor = torch::from_blob(gray.data, {1, 1, gray.rows, gray.cols}, torch::kUInt8)
                   .to(torch::kFloat32)
                   .div_(255.0)
                   .to(device);
  return out;
}

namespace {

torch::Device ParseDevice(const std::string& name) {
  try {
    torch::Device device(name);
    if (device.is_cuda()) {
      RCM_CHECK(torch::cuda::is_available(), "device '", name,
                "' requested but no CUDA device is available to this LibTorch build");
    }
    return device;
  } catch (const c10::Error&) {
    RCM_THROW("unknown device '", name, "' (use cpu, cuda or cuda:N)");
  }
}

std::vector<Point2f> ToPoints(const torch::Tensor& xy, const NetworkImage& image) {
  const auto cpu = xy.to(torch::kCPU, torch::kFloat32).contiguous();
  const float* p = cpu.data_ptr<float>();
  std::vector<Point2f> points(cpu.size(0));
  for (size_t i = 0; i < points.size(); ++i) {
    // Pixel centres are at integer coordinates in both images.
    points[i] = {static_cast<float>((p[2 * i] + 0.5) * image.scale_x - 0.5),
                 static_cast<float>((p[2 * i + 1] + 0.5) * image.scale_y - 0.5)};
  }
  return points;
}

class RcmMatcher : public Matcher {
 public:
  explicit RcmMatcher(const MatcherOptions& options)
      : RcmMatcher(options, nullptr) {}

  // `model` null: loads options.weights on options.device.
  RcmMatcher(const MatcherOptions& options, RcmModel model)
      : options_(options), device_(torch::kCPU) {
    if (options.threads > 0) torch::set_num_threads(options.threads);
    if (model) {
      model_ = std::move(model);
      device_ = model_->parameters().front().device();
    } else {
      device_ = ParseDevice(options.device);
      model_ = LoadRcmModel(options.weights, device_);
    }
    inference_.max_keypoints = options.max_keypoints;
    inference_.match_threshold = options.match_threshold;
    inference_.keypoint_threshold = options.keypoint_threshold;
    inference_.Check();
  }

  std::string Name() const override { return VariantName(model_->config.variant); }

  Matches Match(const cv::Mat& image0, const cv::Mat& image1) override {
    torch::InferenceMode guard;
    const int stride = model_->config.size_multiple();
    const auto a = PrepareImage(image0, stride, options_.resize_long_side, device_);
    const auto b = PrepareImage(image1, stride, options_.resize_long_side, device_);
    const auto out = model_->MatchPair(a.tensor, b.tensor, inference_,
                                       {a.valid_height, a.valid_width},
                                       {b.valid_height, b.valid_width});
    Matches m;
    m.switched = out.switched;
    m.switch_probability = out.switch_probs[0].item<float>();
    m.points0 = ToPoints(out.mkpts0_f, a);
    m.points1 = ToPoints(out.mkpts1_f, b);
    const auto conf = out.mconf.to(torch::kCPU).contiguous();
    m.confidence.assign(conf.data_ptr<float>(), conf.data_ptr<float>() + conf.numel());
    m.source_keypoints = ToPoints(out.keypoints0, out.switched ? b : a);
    return m;
  }

 private:
  MatcherOptions options_;
  torch::Device device_;
  RcmModel model_{nullptr};
  InferenceOptions inference_;
};

}  // namespace

std::unique_ptr<Matcher> CreateRcmMatcher(const MatcherOptions& options) {
  RCM_CHECK(options.method == MatcherMethod::kRcm || options.method == MatcherMethod::kRcmLite,
            "CreateRcmMatcher needs method rcm or rcm-lite, got ",
            MatcherMethodName(options.method));
  RCM_CHECK(!options.weights.empty(), "no weights file given for ",
            MatcherMethodName(options.method));
  return std::make_unique<RcmMatcher>(options);
}

std::unique_ptr<Matcher> CreateRcmMatcher(const MatcherOptions& options, RcmModel model) {
  RCM_CHECK(model, "CreateRcmMatcher: no model given");
  return std::make_unique<RcmMatcher>(options, std::move(model));
}

}  // namespace rcm
