// The RCM / RCM-Lite matcher behind the Matcher interface: converts OpenCV
// images to tensors, resizes or pads them to the coarse stride, runs the
// network and maps the matches back to the given images' pixels.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <torch/torch.h>

#include "rcm/matching/matcher.h"
#include "rcm/model/config.h"
#include "rcm/model/rcm_model.h"

namespace rcm {

// An image prepared for the network: [1, 1, H, W] in [0, 1], H and W
// multiples of the stride, the unpadded region, and the factors that map
// network pixels back to the caller's pixels: x_caller = (x_net + 0.5)·scale − 0.5
// (pixel centres at integer coordinates).
struct NetworkImage {
  torch::Tensor tensor;
  int64_t valid_height = 0;
  int64_t valid_width = 0;
  double scale_x = 1.0;
  double scale_y = 1.0;
};

// Converts an 8-bit image (gray or colour) for the network. resize_long_side
// > 0 resizes so the long side has that many pixels (each side rounded to a
// multiple of `stride`); 0 keeps the size and zero-pads bottom/right to the
// next multiple. Throws rcm::Error on an empty image or one smaller than the
// stride.
NetworkImage PrepareImage(const cv::Mat& image, int stride, int resize_long_side,
                          const torch::Device& device);

// Network pixels xy [N, 2] (any device, float) to the caller's pixels of
// `image`, by its scale factors.
std::vector<Point2f> ToCallerPoints(const torch::Tensor& xy, const NetworkImage& image);

// "cpu", "cuda" or "cuda:N" as a device; throws rcm::Error on another name, or
// on CUDA when this LibTorch has no CUDA device.
torch::Device ParseDevice(const std::string& name);

// options.method must be kRcm or kRcmLite; options.weights a safetensors file
// (the variant is taken from its keys). Throws rcm::Error when the weights are
// missing, corrupt or mismatched, or the device is unavailable.
std::unique_ptr<Matcher> CreateRcmMatcher(const MatcherOptions& options);

// The same matcher over a model already in memory (e.g. one being trained,
// for validation on real data): options.weights and options.device are
// ignored, the model's device is used, and the model is shared, not copied
// (the caller keeps it in eval mode while matching).
std::unique_ptr<Matcher> CreateRcmMatcher(const MatcherOptions& options, RcmModel model);

// The RCM matcher over a set of images: each image is prepared and run
// through the extractor once (Extract), each pair through MatchExtracted
// (rcm/matching/image_set_matcher.h).
class ImageSetMatcher;
struct ImageSetMatcherOptions;
std::unique_ptr<ImageSetMatcher> CreateRcmImageSetMatcher(const std::vector<std::string>& paths,
                                                          const ImageSetMatcherOptions& options);

}  // namespace rcm
