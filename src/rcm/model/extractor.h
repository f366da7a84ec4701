// The shared U-Net (spec §1–2), the view switcher (§3) and the per-image
// descriptor branches (§4–5). All parameters live under `extractor.`.
#pragma once

#include <torch/torch.h>

#include "rcm/model/config.h"
#include "rcm/model/layers.h"

namespace rcm {

// Feature maps of a batch of images [B, 1, H, W] (H, W multiples of the
// coarse stride).
struct ImageFeatures {
  torch::Tensor scores;  // [B, H, W] detector scores after NMS
  torch::Tensor d1;      // [B, 64, H/2, W/2]   decoder, fine level (before cpe)
  torch::Tensor d2;      // [B, 128, H/4, W/4]
  torch::Tensor cDa;     // [B, 256, H/8, W/8]  SuperPoint descriptor head (not normalised)
  torch::Tensor d4;      // [B, 256, H/16, W/16] RCM-Lite only
  torch::Tensor feat_f;  // [B, 64, H/2, W/2]   fine features d1 + cpe_f(d1)
  torch::Tensor logits;  // [B, 65, H/8, W/8]   detector logits (before the softmax; training)
  torch::Tensor x3;      // [B, 128, H/8, W/8]  encoder output (the heads' input; training)

  // Every map split into its batch rows [b, b+1) (views). Under autograd the
  // backward of a split is one concatenation, where a narrow per row would
  // zero-fill a whole-batch gradient map for each.
  std::vector<ImageFeatures> Split() const;
};

struct ExtractorImpl : torch::nn::Module {
  explicit ExtractorImpl(const ModelConfig& config);

  // Encoder, detector (softmax, depth-to-space, NMS with `nms_radius`),
  // descriptor head and decoder. `strip_elements` > 0 runs the encoder's
  // full- and half-resolution blocks in row strips of that many floats per
  // full-resolution map (InferenceOptions::encoder_strip_elements; same
  // values, a fraction of the peak memory). `encoder`, when given, is the
  // module whose encoder and detector (conv1a–conv4b, convPa/convPb) run, on
  // `images` in its own number format, instead of this one's; the descriptor
  // head and decoder run in this module's format on its maps. bf16 inference
  // passes the float32 extractor: keypoints and scores are float32's
  // exactly, and the decoder runs in bf16. The logits and scores are
  // float32 either way.
  ImageFeatures Forward(const torch::Tensor& images, int nms_radius, long strip_elements = 0,
                        ExtractorImpl* encoder = nullptr);

  // x1 of spec §1 (conv1a–conv2b with the pool between), in row strips when
  // `strip_elements` > 0 (see Forward).
  torch::Tensor EncodeHighResolution(const torch::Tensor& images, long strip_elements);

  // Stores the 4-D weights channels-last, the layout the convolutions are
  // fastest in on CPU (values unchanged; saved files stay in standard layout).
  void UseChannelsLast();

  // The descriptor head, cDa = convDb(relu(convDa(x3))) (§1), and RCM-Lite's
  // 1/16 level d4 = conv5b(relu(conv5a(maxpool2(cDa)))) (§2), as Forward
  // computes them; for training them on their own (rcm/train/descriptor_trainer.h).
  torch::Tensor DescriptorHead(const torch::Tensor& x3);
  torch::Tensor LiteCoarseLevel(const torch::Tensor& cDa);

  // §3: probabilities [B, 2] that image B (p[:, 0]) is the larger-scale image,
  // from the descriptor maps of image A [B,256,hA,wA] and image B.
  torch::Tensor EstimateScale(const torch::Tensor& cDa_a, const torch::Tensor& cDa_b);

  // §4: source descriptors [1, 256, N] at keypoints [N, 2] (x, y) of image 0 of `f`.
  torch::Tensor SparseDescriptors(const ImageFeatures& f, const torch::Tensor& keypoints);
  // §5: target descriptors [1, 256, h_c·w_c] of the dense grid of image 0 of `f`.
  torch::Tensor DenseDescriptors(const ImageFeatures& f);

  ModelConfig config;
  torch::nn::Conv2d conv1a{nullptr}, conv1b{nullptr}, conv2a{nullptr}, conv2b{nullptr},
      conv3a{nullptr}, conv3b{nullptr}, conv4a{nullptr}, conv4b{nullptr};
  torch::nn::Conv2d convPa{nullptr}, convPb{nullptr}, convDa{nullptr}, convDb{nullptr};
  torch::nn::Conv2d conv5a{nullptr}, conv5b{nullptr}, conv6a{nullptr}, conv6b{nullptr};  // Lite
  torch::nn::Conv2d conv7a{nullptr}, conv7b{nullptr}, conv8a{nullptr}, conv8b{nullptr};
  UpConv up1{nullptr}, up2{nullptr}, up3{nullptr};  // up1: Lite only
  torch::nn::Conv2d cpe_f{nullptr};
  torch::nn::Conv2d convSa{nullptr}, convSb{nullptr};
  torch::nn::Sequential scale{nullptr};
  torch::nn::Conv1d lin0{nullptr}, lin1{nullptr}, lin2{nullptr}, merge_c{nullptr};  // lin0: Lite
};
TORCH_MODULE(Extractor);

// §1: non-maximum suppression of a score map [B, H, W].
torch::Tensor SimpleNms(const torch::Tensor& scores, int radius);

// §4.1: keypoints of one score map [H, W]: (x, y) [N, 2] float and scores [N].
// Only the top-left valid_h × valid_w region is searched (the rest is padding).
struct Keypoints {
  torch::Tensor xy;
  torch::Tensor scores;
};
Keypoints SelectKeypoints(const torch::Tensor& scores, int64_t valid_h, int64_t valid_w,
                          const InferenceOptions& options);

}  // namespace rcm
