// The whole RCM / RCM-Lite network (rcm-spec.md): extraction, view switching,
// semi-sparse attention, many-to-one assignment and fine refinement, with the
// authors' parameter names, plus strict loading from safetensors.
#pragma once

#include <torch/torch.h>

#include <map>
#include <string>
#include <vector>

#include "rcm/model/assignment.h"
#include "rcm/model/attention.h"
#include "rcm/model/config.h"
#include "rcm/model/extractor.h"
#include "rcm/model/fine.h"

namespace rcm {

struct ImageSize {
  int64_t height = 0;
  int64_t width = 0;
};

// Everything the network computes for one pair. "Source"/"target" tensors are
// in the frame after the view switch (source = the sparse image, image 1 of
// the caller when `switched`); mkpts*_f are in the caller's frame.
struct PairOutput {
  bool switched = false;
  torch::Tensor switch_probs;  // [2]: p[0] = "switch" (image 1 has the larger scale)

  torch::Tensor keypoints0, scores0;  // source keypoints (x, y) [N, 2] and scores [N]
  torch::Tensor keypoints1, scores1;  // target grid points [h_c·w_c, 2] and scores
  torch::Tensor grid_mask;            // [h_c·w_c] bool (false = padding), or undefined
  torch::Tensor descriptors0;         // [256, N] sparse branch, before attention
  torch::Tensor descriptors1;         // [256, h_c·w_c] dense branch, before attention
  torch::Tensor desc0, desc1;         // after the 5 attention layers
  AssignmentSummary assignment;       // per source point, [N] each

  torch::Tensor i_ids, j_ids, mconf;  // coarse matches [M]
  torch::Tensor mkpts0_c, mkpts1_c;   // [M, 2] keypoint and grid point (source/target frame)
  torch::Tensor expec_f;              // [M, 3] (x̂, ŷ, std)
  torch::Tensor mkpts0_f, mkpts1_f;   // [M, 2] final matches in image 0 and image 1
};

struct RcmModelImpl : torch::nn::Module {
  explicit RcmModelImpl(const ModelConfig& config);

  // Matches a batch of pairs of equal-sized images [B, 1, H, W] (grayscale in
  // [0, 1], H and W multiples of config.size_multiple()). `valid0/1`, when
  // given (one per pair), mark the unpadded top-left region of each image.
  std::vector<PairOutput> Match(const torch::Tensor& images0, const torch::Tensor& images1,
                                const InferenceOptions& options,
                                const std::vector<ImageSize>& valid0 = {},
                                const std::vector<ImageSize>& valid1 = {});

  // One pair whose images may differ in size ([1, 1, H, W] each).
  PairOutput MatchPair(const torch::Tensor& image0, const torch::Tensor& image1,
                       const InferenceOptions& options, ImageSize valid0 = {},
                       ImageSize valid1 = {});

  // The two halves of MatchPair, for matching one image against many (rcm
  // sfm): Extract runs the extractor on one image [1, 1, H, W] (encoder,
  // detector, descriptor head, decoder; no training logits), MatchExtracted
  // the switcher, attention, assignment and fine stage on two such results.
  // MatchExtracted(Extract(a), Extract(b)) equals MatchPair(a, b) exactly.
  // valid*: the unpadded region (default: the whole map).
  ImageFeatures Extract(const torch::Tensor& image, const InferenceOptions& options);
  PairOutput MatchExtracted(const ImageFeatures& f0, const ImageFeatures& f1,
                            const InferenceOptions& options, ImageSize valid0 = {},
                            ImageSize valid1 = {});

  // The semi-sparse form with the source's keypoints given instead of
  // detected (rcm localize: a map image's triangulated keypoints, so that
  // every match lands on a 3-D point): image 0 is the source whatever the
  // view switcher says (switch_probs still reports it; switched is false).
  // keypoints0 [N, 2] (x, y) in network pixels of image 0; those outside
  // its valid region are dropped. Scores are the detector's at the nearest
  // pixel. Matches' source points are the given keypoints exactly.
  PairOutput MatchWithKeypoints(const ImageFeatures& f0, const ImageFeatures& f1,
                                const torch::Tensor& keypoints0, const InferenceOptions& options,
                                ImageSize valid0 = {}, ImageSize valid1 = {});

  // The epipolar-guided second pass (a test-time pass, not the paper's): the
  // first pass's source keypoints and attended descriptors kept, each source
  // point assigned again among the target cells whose grid point lies within
  // `band` network pixels of its epipolar line (and the dustbin), then the
  // fine stage. fundamental [3, 3]: x1ᵀ F x0 = 0 in network pixels of image 0
  // and image 1 (whichever was the source). `first` must come from
  // MatchExtracted on f0 and f1 (the same options).
  PairOutput MatchAlongEpipolarLines(const PairOutput& first, const ImageFeatures& f0,
                                     const ImageFeatures& f1, const torch::Tensor& fundamental,
                                     double band, const InferenceOptions& options);

  // §6: position encoding and attention. desc* [1, 256, N*], keypoints [N*, 2],
  // scores [N*], image sizes for normalisation, mask1 [1, N1] or undefined.
  std::pair<torch::Tensor, torch::Tensor> Attend(
      const torch::Tensor& desc0, const torch::Tensor& kpts0, const torch::Tensor& scores0,
      ImageSize size0, const torch::Tensor& desc1, const torch::Tensor& kpts1,
      const torch::Tensor& scores1, ImageSize size1, const torch::Tensor& mask1,
      const InferenceOptions& options,
      std::vector<std::pair<torch::Tensor, torch::Tensor>>* all_layers = nullptr);

  // §8: refines coarse matches (i_ids into the source keypoints, j_ids into
  // the target grid of width grid_w). Returns expec_f [M, 3]; the target point
  // is grid point + expec_f[:, :2]·(w/2)·2.
  torch::Tensor Refine(const torch::Tensor& feat_f_source, const torch::Tensor& feat_f_target,
                       const torch::Tensor& desc0, const torch::Tensor& desc1,
                       const torch::Tensor& keypoints0, const torch::Tensor& i_ids,
                       const torch::Tensor& j_ids, int64_t grid_w);

  const ModelConfig config;
  Extractor extractor{nullptr};
  KeypointEncoder kenc{nullptr};
  AttentionGnn gnn{nullptr};
  Assignment assign{nullptr};
  FineGnn gnn_fine{nullptr};
  torch::Tensor dustbin;  // [1, 256, 1]
  torch::nn::Linear down_proj{nullptr}, merge_feat{nullptr};

 private:
  // The extractor at options.extractor_precision: `extractor` itself, or for
  // bf16 its encoder and detector in float32 and its descriptor head and
  // decoder on a bfloat16 copy (made on first use and again whenever
  // `extractor`'s weights change); all outputs float32.
  ImageFeatures RunExtractor(const torch::Tensor& images, const InferenceOptions& options);
  // given0 defined: MatchWithKeypoints' source keypoints (no switch).
  PairOutput MatchFeatures(const ImageFeatures& f0, const ImageFeatures& f1,
                           const torch::Tensor& switch_probs, ImageSize valid0, ImageSize valid1,
                           const InferenceOptions& options,
                           const torch::Tensor& given0 = torch::Tensor());

  // §7 and §8 on attended descriptors d0 [1, 256, N], d1 [1, 256, M]: the
  // assignment under `mask` ([1, M], [1, N, M] or undefined), the threshold,
  // the fine stage; fills out's assignment and matches (out.keypoints0,
  // keypoints1 and switched must be set).
  void AssignAndRefine(PairOutput& out, const ImageFeatures& src, const ImageFeatures& tgt,
                       const torch::Tensor& d0, const torch::Tensor& d1, const torch::Tensor& mask,
                       int64_t grid_w, const InferenceOptions& options);

  // RunExtractor's bfloat16 copy (not a registered submodule: not saved,
  // loaded or trained) and the fingerprint of the weights it was made from.
  Extractor extractor_bf16_{nullptr};
  std::vector<int64_t> extractor_bf16_source_;
};
TORCH_MODULE(RcmModel);

// The variant a set of weights belongs to, from its keys (RCM-Lite has the
// 1/16 decoder level `extractor.conv5a`).
Variant DetectVariant(const std::map<std::string, torch::Tensor>& weights);

// Prefix of the model's tensors in a training checkpoint
// (rcm/train/checkpoint.h writes it, ModelTensors recognises it).
inline constexpr char kCheckpointModelPrefix[] = "model/";

// The model's tensors under the model's own names, from any of the files we
// load: inference weights (as they are), our training checkpoints (the
// tensors under kCheckpointModelPrefix, prefix removed; the optimizer and
// trainer state beside them dropped), and the authors' Lightning checkpoints
// (every key prefixed `matcher.`, prefix removed).
std::map<std::string, torch::Tensor> ModelTensors(std::map<std::string, torch::Tensor> weights);

// Builds the model the weights describe (after ModelTensors) and loads them
// strictly (a missing, unexpected or wrongly shaped tensor is an error naming
// it). F16/BF16 are upcast to float32. `source_name` names the weights in errors.
RcmModel BuildRcmModel(std::map<std::string, torch::Tensor> weights,
                       const std::string& source_name);

// Reads a safetensors file (inference weights or a training checkpoint) and
// builds the model (see BuildRcmModel), in eval mode on `device`.
RcmModel LoadRcmModel(const std::string& path, const torch::Device& device = torch::kCPU);

}  // namespace rcm
