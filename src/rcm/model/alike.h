// ALIKE, a learned local feature with a dense descriptor map (Zhao et al.,
// "ALIKE: Accurate and Lightweight Keypoint Detection and Descriptor
// Extraction", IEEE TMM 2022), as ../shared/pretrained/README.md describes the
// authors' ALNet and ALike.extract_dense_map: the network under the authors'
// tensor names (so their weights load strictly), and their keypoint detector
// DKD on its score map. Used as a baseline matcher (rcm/matching/alike_matcher.h)
// and as a descriptor teacher. LibTorch only.
//
// Weights: BSD 3-Clause, © 2022 Zhao Xiaoming (../shared/pretrained/LICENSE.alike).
#pragma once

#include <torch/torch.h>

#include <map>
#include <optional>
#include <string>
#include <vector>

namespace rcm {

enum class AlikeVariant {
  kAlikeN,  // c = 16, 32, 64, 128; one head convolution (0.33 M parameters)
  kAlikeL,  // c = 32, 64, 128, 128; convhead1 + ReLU before convhead2 (0.66 M)
};

// "alike-n" / "alike-l"; ParseAlikeVariant throws rcm::Error on anything else.
std::string AlikeVariantName(AlikeVariant variant);
AlikeVariant ParseAlikeVariant(const std::string& name);

struct AlikeConfig {
  AlikeVariant variant = AlikeVariant::kAlikeL;

  explicit AlikeConfig(AlikeVariant v = AlikeVariant::kAlikeL) : variant(v) {}
  // Channels of block1..block4 (full, 1/2, 1/8, 1/32 resolution).
  int64_t c1() const { return variant == AlikeVariant::kAlikeN ? 16 : 32; }
  int64_t c2() const { return variant == AlikeVariant::kAlikeN ? 32 : 64; }
  int64_t c3() const { return variant == AlikeVariant::kAlikeN ? 64 : 128; }
  int64_t c4() const { return 128; }
  // Descriptor dimension (each of conv1..conv4 gives dim / 4 channels).
  int64_t dim() const { return 128; }
  // alike-n has no convhead1: convhead2 reads the concatenated features.
  bool single_head() const { return variant == AlikeVariant::kAlikeN; }
  // Forward pads the input at the bottom and right to a multiple of this
  // (the 1/32 level), and crops the outputs back.
  static constexpr int64_t kSizeMultiple = 32;
};

struct AlikeOutput {
  // [B, dim, H, W], unit L2 norm over the channels at every pixel.
  torch::Tensor descriptor_map;
  // [B, 1, H, W] in (0, 1): sigmoid of the head's last channel.
  torch::Tensor scores_map;
};

// block1: x = relu(bn2(conv2(relu(bn1(conv1(x)))))), 3×3 convolutions
// without bias, padding 1.
struct AlikeConvBlockImpl : torch::nn::Module {
  AlikeConvBlockImpl(int64_t in, int64_t out);
  torch::Tensor forward(const torch::Tensor& x) const;
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr};
  torch::nn::BatchNorm2d bn1{nullptr}, bn2{nullptr};
};
TORCH_MODULE(AlikeConvBlock);

// block2..block4: relu(bn2(conv2(relu(bn1(conv1(x))))) + downsample(x)),
// downsample a 1×1 convolution with bias.
struct AlikeResBlockImpl : torch::nn::Module {
  AlikeResBlockImpl(int64_t in, int64_t out);
  torch::Tensor forward(const torch::Tensor& x) const;
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, downsample{nullptr};
  torch::nn::BatchNorm2d bn1{nullptr}, bn2{nullptr};
};
TORCH_MODULE(AlikeResBlock);

// The authors' ALNet. Registered names are the checkpoint's: block1.conv1,
// block1.bn1, …, block4.downsample, conv1..conv4, convhead1 (alike-l only),
// convhead2. BatchNorms (eps 1e-5) always use their running statistics
// (the authors' eval mode), whatever train()/eval() says, so the network is a
// fixed function of its weights: safe as a teacher inside a training loop.
struct AlikeImpl : torch::nn::Module {
  explicit AlikeImpl(const AlikeConfig& config);

  // rgb [B, 3, H, W] in [0, 1] (any H, W >= 1, float32, on the model's
  // device). The input is zero-padded at the bottom and right to a multiple
  // of 32, then
  //   x1 = block1(rgb)                 full resolution
  //   x2 = block2(maxpool2(x1))        1/2
  //   x3 = block3(maxpool4(x2))        1/8
  //   x4 = block4(maxpool4(x3))        1/32
  //   x  = cat[relu(conv1(x1)), up(relu(conv2(x2))), up(relu(conv3(x3))),
  //            up(relu(conv4(x4)))]    up: bilinear, align_corners true, to full size
  //   alike-l: x = relu(convhead1(x))
  //   y  = convhead2(x)                [B, dim + 1, H, W]
  // and both outputs are cropped back to H×W: descriptor_map = y[:, :dim]
  // L2-normalised over channels, scores_map = sigmoid(y[:, dim]). Works with
  // autograd on or off (NoGradGuard, InferenceMode); const, and safe to call
  // from several threads at once (it changes no state). Throws rcm::Error on
  // a tensor that is not [B, 3, H, W] floating point.
  AlikeOutput Forward(const torch::Tensor& rgb) const;

  // Stores the convolution weights in channels-last layout, and makes Forward
  // run in it: on the CPU (oneDNN) about 1.3× faster at 800×640, same values
  // to float rounding; descriptor_map then comes out channels-last (call
  // .contiguous() for NCHW). The matcher uses it; call after loading and
  // moving the model.
  void UseChannelsLast();
  bool channels_last() const { return channels_last_; }

  const AlikeConfig config;
  AlikeConvBlock block1{nullptr};
  AlikeResBlock block2{nullptr}, block3{nullptr}, block4{nullptr};
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, conv3{nullptr}, conv4{nullptr};
  torch::nn::Conv2d convhead1{nullptr};  // alike-l only
  torch::nn::Conv2d convhead2{nullptr};

 private:
  bool channels_last_ = false;
};
TORCH_MODULE(Alike);

// The variant a set of ALIKE tensors belongs to: alike-l has convhead1.
// Throws rcm::Error (naming `source_name` and the tensor looked for) when the
// tensors are not ALIKE's (no block1.conv1.weight).
AlikeVariant DetectAlikeVariant(const std::map<std::string, torch::Tensor>& tensors,
                                const std::string& source_name);

// Builds the network the tensors describe (or `expected`, when given: other
// tensors are then an error naming both variants) and loads them strictly
// with LoadStateDict: a missing, unexpected or wrongly shaped tensor, or one
// holding NaN or Inf, is an rcm::Error naming the tensor (and both shapes).
// The authors' num_batches_tracked counters are optional (they do nothing in
// eval mode; absent ones are set to 0). F16/BF16 are upcast. Eval mode, CPU.
Alike BuildAlike(std::map<std::string, torch::Tensor> tensors, const std::string& source_name,
                 std::optional<AlikeVariant> expected = std::nullopt);

// Reads a safetensors file (e.g. ../shared/pretrained/alike-l.safetensors)
// and builds the network (BuildAlike) in eval mode on `device`.
Alike LoadAlike(const std::string& path, const torch::Device& device = torch::kCPU,
                std::optional<AlikeVariant> expected = std::nullopt);

// The authors' keypoint detector DKD, with their test settings as defaults.
struct AlikeKeypointOptions {
  // Non-maximum suppression radius r: a keypoint is the maximum of its
  // (2r + 1)² window of scores_map; also the soft-argmax window.
  int radius = 2;
  // Keypoints keep scores_map > threshold.
  float threshold = 0.2f;
  // At most this many keypoints per image, the highest scores first.
  int max_keypoints = 4096;
  // Maxima within this many pixels of the image border are dropped; < 0:
  // radius + 1 (the soft-argmax window then lies inside the image).
  int border = -1;
  // Temperature of the soft-argmax over the window's scores.
  float temperature = 0.1f;

  int effective_border() const { return border < 0 ? radius + 1 : border; }
  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

struct AlikeKeypoints {
  torch::Tensor keypoints;    // [N, 2] float (x, y), pixel centres at integers
  torch::Tensor scores;       // [N] scores_map at the maxima, descending
  torch::Tensor descriptors;  // [N, dim], unit L2 norm
};

// DKD on each image of `output` (one result per batch item):
//   1. maxima: scores_map == max_pool(scores_map, 2r + 1, stride 1, padding r);
//   2. keep those with score > threshold, at least `border` pixels from the
//      image edge, the max_keypoints highest (ties: lower index first);
//   3. sub-pixel position: soft-argmax over the (2r + 1)² window around each
//      maximum, p = p0 + Σ softmax((s − max s) / temperature) · offset;
//   4. descriptors: descriptor_map bilinearly sampled at p
//      (SampleAlikeDescriptors), L2-normalised again.
// No keypoint above the threshold gives empty tensors ([0, 2], [0], [0, dim]).
// Runs without autograd.
std::vector<AlikeKeypoints> DetectAlikeKeypoints(const AlikeOutput& output,
                                                 const AlikeKeypointOptions& options = {});

// descriptor_map [dim, H, W] (one image) bilinearly sampled at xy [N, 2]
// pixel positions (x, y; pixel centres at integers, so integer positions give
// the map's values exactly; positions outside are clamped to the edge), and
// L2-normalised: [N, dim].
torch::Tensor SampleAlikeDescriptors(const torch::Tensor& descriptor_map, const torch::Tensor& xy);

}  // namespace rcm
