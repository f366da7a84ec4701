#include "rcm/matching/rcm_matcher.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <mutex>

#include <opencv2/imgproc.hpp>

#include "rcm/io/image.h"
#include "rcm/matching/image_set_matcher.h"
#include "rcm/matching/multi_pass.h"
#include "rcm/matching/match_geometry.h"
#include "rcm/matching/overlap_zoom.h"
#include "rcm/model/model_metadata.h"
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
    // The multi-pass matchers resize with the same function (overlap_zoom.cc).
    gray = ResizeLongSide(gray, resize_long_side, stride, &out.scale_x, &out.scale_y);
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

std::vector<Point2f> ToCallerPoints(const torch::Tensor& xy, const NetworkImage& image) {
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

namespace {

using SourceOffset = std::array<float, 2>;

// Source points [N, 2] in network pixels (whole pixels: detected keypoints)
// moved by the source offset of their parity (MatcherOptions::source_offset).
torch::Tensor OffsetSourcePoints(const torch::Tensor& xy, const SourceOffset& offset) {
  if ((offset[0] == 0.f && offset[1] == 0.f) || xy.numel() == 0) return xy;
  const auto odd = torch::remainder(torch::round(xy), 2).eq(1);
  return xy + torch::where(odd, torch::full({}, offset[1], xy.options()),
                           torch::full({}, offset[0], xy.options()));
}

// The network's output for a pair as Matches in the callers' pixels, without
// the matches whose fine std exceeds max_fine_std (> 0), the source points
// moved by `source_offset`.
Matches ToMatches(const PairOutput& out, const NetworkImage& a, const NetworkImage& b,
                  float max_fine_std, const SourceOffset& source_offset) {
  Matches m;
  m.switched = out.switched;
  m.switch_probability = out.switch_probs[0].item<float>();
  torch::Tensor points0 = out.mkpts0_f, points1 = out.mkpts1_f, confidence = out.mconf;
  if (max_fine_std > 0 && out.expec_f.size(0) > 0) {
    const auto keep = out.expec_f.select(1, 2) <= max_fine_std;
    points0 = points0.index({keep});
    points1 = points1.index({keep});
    confidence = confidence.index({keep});
  }
  torch::Tensor& source = out.switched ? points1 : points0;
  source = OffsetSourcePoints(source, source_offset);
  m.points0 = ToCallerPoints(points0, a);
  m.points1 = ToCallerPoints(points1, b);
  const auto conf = confidence.to(torch::kCPU).contiguous();
  m.confidence.assign(conf.data_ptr<float>(), conf.data_ptr<float>() + conf.numel());
  m.source_keypoints =
      ToCallerPoints(OffsetSourcePoints(out.keypoints0, source_offset), out.switched ? b : a);
  return m;
}

// The epipolar-guided second pass (MatcherOptions::epipolar_band) on a first
// pass `first` = MatchExtracted(f0, f1): F fitted to its matches in network
// pixels; `first` itself when the band is 0, there are too few matches or
// the fit fails.
PairOutput GuidedPass(RcmModelImpl& model, const PairOutput& first, const ImageFeatures& f0,
                      const ImageFeatures& f1, float band, const InferenceOptions& inference) {
  constexpr int kMinInliers = 16;
  if (band <= 0.f || first.mkpts0_f.size(0) < kMinInliers) return first;
  NetworkImage unit;  // network pixels as they are
  unit.scale_x = unit.scale_y = 1.0;
  Matches net;
  net.points0 = ToCallerPoints(first.mkpts0_f, unit);
  net.points1 = ToCallerPoints(first.mkpts1_f, unit);
  const MatchModelFit fit = FitMatchModel(net, GeometryModel::kFundamental, 1.0);
  if (!fit.success || fit.num_inliers < kMinInliers) return first;
  // The model takes F to its own dtype and device.
  const auto F = torch::from_blob(const_cast<double*>(fit.matrix.val), {3, 3}, torch::kDouble);
  return model.MatchAlongEpipolarLines(first, f0, f1, F, band, inference);
}

class RcmMatcher : public Matcher {
 public:
  explicit RcmMatcher(const MatcherOptions& options)
      : RcmMatcher(options, nullptr) {}

  // `model` null: loads options.weights on options.device.
  RcmMatcher(const MatcherOptions& options, RcmModel model)
      : options_(options), device_(torch::kCPU) {
    if (options.threads > 0) torch::set_num_threads(options.threads);
    // The threshold and the fine bound: the options', else the weights'
    // calibrated ones (a model in memory has none), else the paper's
    // threshold and every match.
    Calibration calibrated;
    if (model) {
      model_ = std::move(model);
      device_ = model_->parameters().front().device();
    } else {
      device_ = ParseDevice(options.device);
      model_ = LoadRcmModel(options.weights, device_);
      calibrated = ReadCalibration(options.weights);
      // A file of the other variant would run without a word as that
      // variant: refuse it, naming both.
      const Variant asked = RcmVariant(options.method);
      RCM_CHECK(model_->config.variant == asked, "method ", MatcherMethodName(options.method),
                " was asked for, but ", options.weights, " holds ",
                VariantName(model_->config.variant), " weights (use method ",
                VariantName(model_->config.variant), " or ", VariantName(asked), " weights)");
    }
    inference_.max_keypoints = options.max_keypoints;
    inference_.match_threshold =
        options.match_threshold.value_or(calibrated.match_threshold.value_or(kPaperMatchThreshold));
    max_fine_std_ = options.max_fine_std.value_or(calibrated.max_fine_std.value_or(0.f));
    source_offset_ =
        options.source_offset.value_or(calibrated.source_offset.value_or(SourceOffset{0.f, 0.f}));
    zoom_gap_ = options.zoom_gap.value_or(calibrated.zoom_gap.value_or(0.f));
    epipolar_band_ = options.epipolar_band.value_or(calibrated.epipolar_band.value_or(0.f));
    inference_.peak_ratio = options.peak_ratio.value_or(calibrated.peak_ratio.value_or(1.f));
    inference_.keypoint_threshold = options.keypoint_threshold;
    inference_.SetPrecision(options.precision);
    RCM_CHECK(options.precision == Precision::kFloat32 || device_.is_cpu(),
              "bf16 precision runs on the CPU only; the model is on ", device_.str());
    inference_.Check();
  }

  std::string Name() const override { return VariantName(model_->config.variant); }

  Matches Match(const cv::Mat& image0, const cv::Mat& image1) override {
    return MatchPair(image0, image1, inference_);
  }
  Matches MatchWithSource0(const cv::Mat& image0, const cv::Mat& image1) override {
    InferenceOptions inference = inference_;
    inference.keep_image0_source = true;
    return MatchPair(image0, image1, inference);
  }

  RcmModel model() const { return model_; }
  const InferenceOptions& inference() const { return inference_; }
  // The bound in use: the options', the weights' or 0.
  float max_fine_std() const { return max_fine_std_; }
  // The source offset in use: the options', the weights' or {0, 0}.
  const SourceOffset& source_offset() const { return source_offset_; }
  // The overlap zoom's gap in use (run by CreateMatcher's wrapper or an image
  // set matcher, not here): the options', the weights' or 0 (off).
  float zoom_gap() const { return zoom_gap_; }
  // The epipolar-guided pass's band in use (0: off).
  float epipolar_band() const { return epipolar_band_; }
  const torch::Device& device() const { return device_; }

 private:
  MatcherOptions options_;
  torch::Device device_;
  RcmModel model_{nullptr};
  InferenceOptions inference_;
  float max_fine_std_ = 0.f;
  SourceOffset source_offset_{0.f, 0.f};
  float zoom_gap_ = 0.f;
  float epipolar_band_ = 0.f;
  std::mutex mutex_;

  Matches MatchPair(const cv::Mat& image0, const cv::Mat& image1,
                    const InferenceOptions& inference) {
    // One pair at a time: the network reuses workspaces (attention score
    // blocks) between calls, so calls from several threads are serialised.
    std::lock_guard<std::mutex> lock(mutex_);
    torch::InferenceMode guard;
    const int stride = model_->config.size_multiple();
    const auto a = PrepareImage(image0, stride, options_.resize_long_side, device_);
    const auto b = PrepareImage(image1, stride, options_.resize_long_side, device_);
    const ImageSize valid_a{a.valid_height, a.valid_width}, valid_b{b.valid_height, b.valid_width};
    if (epipolar_band_ <= 0.f) {
      const auto out = model_->MatchPair(a.tensor, b.tensor, inference, valid_a, valid_b);
      return ToMatches(out, a, b, max_fine_std_, source_offset_);
    }
    // The guided pass reuses the extractions: the two halves of MatchPair.
    const ImageFeatures fa = model_->Extract(a.tensor, inference);
    const ImageFeatures fb = model_->Extract(b.tensor, inference);
    const auto first = model_->MatchExtracted(fa, fb, inference, valid_a, valid_b);
    const auto out = GuidedPass(*model_, first, fa, fb, epipolar_band_, inference);
    return ToMatches(out, a, b, max_fine_std_, source_offset_);
  }
};

// Extraction once per image (LRU), MatchExtracted per pair.
class RcmImageSetMatcher : public ImageSetMatcher {
 public:
  RcmImageSetMatcher(std::vector<std::string> paths, const ImageSetMatcherOptions& options)
      : paths_(std::move(paths)), options_(options), matcher_(options.matcher),
        cache_(options.cache_images) {
    // The overlap zoom as CreateMatcher sets it up: the options' gap, else
    // the weights'. Its passes run on the images as the network sees them
    // (resized here), through a matcher of the same model and settings that
    // does not resize.
    zoom_.gap = matcher_.zoom_gap();
    if (zoom_.gap > 0) {
      zoom_.resize_long_side = options.matcher.resize_long_side;
      zoom_.resize_stride = matcher_.model()->config.size_multiple();
      MatcherOptions plain = options.matcher;
      plain.resize_long_side = 0;
      plain.match_threshold = matcher_.inference().match_threshold;
      plain.max_fine_std = matcher_.max_fine_std();
      plain.source_offset = matcher_.source_offset();
      plain.epipolar_band = matcher_.epipolar_band();
      plain.peak_ratio = matcher_.inference().peak_ratio;
      zoom_matcher_ = std::make_unique<RcmMatcher>(plain, matcher_.model());
    }
  }

  Matches Match(int i, int j) override {
    ++stats_.pairs;
    if (!options_.reuse) {  // every pair from scratch: the baseline
      const cv::Mat image_i = ReadGrayImage(At(i)), image_j = ReadGrayImage(At(j));
      if (!zoom_matcher_) return matcher_.Match(image_i, image_j);
      Matches m = MatchWithOverlapZoom(*zoom_matcher_, image_i, image_j, zoom_);
      if (m.zoom != 1.0) ++stats_.zoomed;
      return m;
    }
    torch::InferenceMode guard;
    // Copies of the cache entries (tensors share their storage): Get(j) may
    // drop image i from a small cache.
    const Entry a = Get(i);
    const Entry b = Get(j);
    const auto out = GuidedPass(
        *matcher_.model(),
        matcher_.model()->MatchExtracted(a.features, b.features, matcher_.inference(),
                                         {a.image.valid_height, a.image.valid_width},
                                         {b.image.valid_height, b.image.valid_width}),
        a.features, b.features, matcher_.epipolar_band(), matcher_.inference());
    if (!zoom_matcher_) {
      return ToMatches(out, a.image, b.image, matcher_.max_fine_std(), matcher_.source_offset());
    }
    // The first pass in the network's pixels (the images as resized), where
    // the zoom plans and runs, then mapped back as ToMatches would (the same
    // floats); the photos are read again only for a pair that zooms.
    NetworkImage na = a.image, nb = b.image;
    na.scale_x = na.scale_y = nb.scale_x = nb.scale_y = 1.0;
    Matches m = ToMatches(out, na, nb, matcher_.max_fine_std(), matcher_.source_offset());
    const NetworkImage& target = m.switched ? a.image : b.image;
    const cv::Size target_size(static_cast<int>(target.valid_width),
                               static_cast<int>(target.valid_height));
    OverlapZoomTrace plan;
    if (PlanOverlapZoom(m, target_size, zoom_, &plan)) {
      m = RunOverlapZoom(*zoom_matcher_, AsNetworkSees(i), AsNetworkSees(j), std::move(m), zoom_,
                         plan);
      if (m.zoom != 1.0) ++stats_.zoomed;
    }
    MapMatchesBack(m, a.image.scale_x, a.image.scale_y, b.image.scale_x, b.image.scale_y);
    return m;
  }
  Matches MatchWithSourceKeypoints(int i, int j,
                                   const std::vector<Point2f>& keypoints_i) override {
    ++stats_.pairs;
    torch::InferenceMode guard;
    const Entry a = Get(i);
    const Entry b = Get(j);
    // Caller pixels to network pixels: x_net = (x + 0.5) / scale - 0.5.
    auto xy = torch::empty({static_cast<int64_t>(keypoints_i.size()), 2}, torch::kFloat);
    auto acc = xy.accessor<float, 2>();
    for (size_t k = 0; k < keypoints_i.size(); ++k) {
      acc[k][0] = static_cast<float>((keypoints_i[k].x + 0.5) / a.image.scale_x - 0.5);
      acc[k][1] = static_cast<float>((keypoints_i[k].y + 0.5) / a.image.scale_y - 0.5);
    }
    const auto out = matcher_.model()->MatchWithKeypoints(
        a.features, b.features, xy.to(matcher_.device()), matcher_.inference(),
        {a.image.valid_height, a.image.valid_width}, {b.image.valid_height, b.image.valid_width});
    // The given keypoints are the source points exactly: no offset.
    return ToMatches(out, a.image, b.image, matcher_.max_fine_std(), SourceOffset{0.f, 0.f});
  }
  std::vector<Point2f> Keypoints(int i) override {
    torch::InferenceMode guard;
    const Entry& e = Get(i);
    const rcm::Keypoints k = SelectKeypoints(e.features.scores[0], e.image.valid_height,
                                        e.image.valid_width, matcher_.inference());
    // As the matches' source points are moved, so that they stay these keypoints.
    return ToCallerPoints(OffsetSourcePoints(k.xy, matcher_.source_offset()), e.image);
  }
  cv::Size Size(int i) override { return Get(i).size; }
  std::string Name() const override { return matcher_.Name(); }

 private:
  struct Entry {
    NetworkImage image;  // scales and valid region (the tensor itself is dropped)
    ImageFeatures features;
    cv::Size size;
  };
  const std::string& At(int i) const { return ImagePath(paths_, i); }
  // Image i as PrepareImage resizes it (before its padding).
  cv::Mat AsNetworkSees(int i) const {
    const cv::Mat gray = ReadGrayImage(At(i));
    if (options_.matcher.resize_long_side <= 0) return gray;
    double sx = 1, sy = 1;
    return ResizeLongSide(gray, options_.matcher.resize_long_side,
                          matcher_.model()->config.size_multiple(), &sx, &sy);
  }
  const Entry& Get(int i) {
    return cache_.Get(i, stats_, [&] {
      torch::InferenceMode guard;
      const cv::Mat gray = ReadGrayImage(At(i));
      Entry e;
      e.size = gray.size();
      e.image = PrepareImage(gray, matcher_.model()->config.size_multiple(),
                             options_.matcher.resize_long_side, matcher_.device());
      e.features = matcher_.model()->Extract(e.image.tensor, matcher_.inference());
      e.image.tensor = torch::Tensor();
      return e;
    });
  }

  std::vector<std::string> paths_;
  ImageSetMatcherOptions options_;
  RcmMatcher matcher_;
  ImageLru<Entry> cache_;
  // The overlap zoom (gap 0: off) and its passes' matcher (null when off).
  OverlapZoomOptions zoom_;
  std::unique_ptr<RcmMatcher> zoom_matcher_;
};

}  // namespace

std::unique_ptr<ImageSetMatcher> CreateRcmImageSetMatcher(const std::vector<std::string>& paths,
                                                          const ImageSetMatcherOptions& options) {
  RCM_CHECK(!options.matcher.weights.empty(), "no weights file given for ",
            MatcherMethodName(options.matcher.method));
  return std::make_unique<RcmImageSetMatcher>(paths, options);
}

std::unique_ptr<Matcher> CreateRcmMatcher(const MatcherOptions& options) {
  RCM_CHECK(IsRcm(options.method), "CreateRcmMatcher needs method rcm or rcm-lite, got ",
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
