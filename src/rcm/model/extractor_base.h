// Pretrained bases for the extractor: the SuperPoint encoder and detector
// (and descriptor head, when the base has one) that the paper freezes and
// trains RCM on (paper §4.1, spec §1). Three layouts are read, and all come
// out under RCM's `extractor.*` names:
//
//   MagicPoint  `backbone.blockN_M.{0,2}.*`, `detector_head.{convPa,bnPa,convPb,bnPb}.*`:
//               every conv followed by ReLU then BatchNorm (eval), no descriptor
//               head (e.g. ../shared/pretrained/magicpoint_coco_s2.safetensors,
//               MIT). The BatchNorms are folded away (see FoldMagicPoint).
//   SuperPoint  Magic Leap's layout `conv1a.weight` … `convDb.bias` (no
//               BatchNorm): the paper's exact base, renamed only.
//   RCM         `extractor.conv1a.weight` …: what `rcm import-base` writes, or
//               a whole RCM model (its encoder, detector and descriptor head
//               are taken; every other tensor is ignored).
#pragma once

#include <map>
#include <string>
#include <vector>

#include <torch/torch.h>

namespace rcm {

struct RcmModelImpl;

enum class BaseLayout { kMagicPoint, kSuperPoint, kRcm };
std::string BaseLayoutName(BaseLayout layout);  // "magicpoint", "superpoint", "rcm"

// The encoder's and the detector's modules (extractor.<name>), then the
// descriptor head's.
extern const std::vector<std::string> kBaseEncoderDetectorModules;  // conv1a … convPb
extern const std::vector<std::string> kBaseDescriptorModules;       // convDa, convDb

struct ExtractorBase {
  // float32 tensors under RCM's names ("extractor.conv1a.weight", …): weight
  // and bias of each module in `modules`.
  std::map<std::string, torch::Tensor> tensors;
  // The extractor modules the base provides: kBaseEncoderDetectorModules,
  // plus kBaseDescriptorModules when it has a descriptor head.
  std::vector<std::string> modules;
  BaseLayout layout = BaseLayout::kRcm;
  std::string source;  // the file it came from

  bool has_descriptor_head() const;
};

// Reads a base from a safetensors file in any of the layouts above (the
// layout is recognised from the keys). Throws rcm::Error naming the file and
// the tensor on a missing or misshaped tensor, an unexpected tensor (MagicPoint
// and SuperPoint layouts are read strictly), a non-finite value, or a
// BatchNorm that cannot be folded; a file in none of the layouts is an error
// that says which keys were expected.
ExtractorBase ReadExtractorBase(const std::string& path);

// MagicPoint → RCM. The original computes y = BN(relu(conv(x))) per layer,
// BN(z) = s·z + t with s = γ/√(var + eps), t = β − mean·s per channel. RCM has
// no BatchNorm, so each layer's s and t fold into the next convolution: its
// weights are scaled by s per input channel, and Σ W·t joins its bias; the
// max pools commute with s·z + t because s > 0. The last BatchNorm (on the
// logits, no ReLU before it) folds into convPb's outputs. Exact except within
// a few cells of the border, where the original zero-pads the BatchNorm's
// output (t, folded, is then missing from the padded taps). BatchNorm4_2 folds
// into convPa only: x3, which the decoder and the descriptor head also read,
// stays the pre-BatchNorm activation (those parts are trained on it).
// Throws rcm::Error naming the tensor for a missing or misshaped tensor, a
// negative variance, or a scale s ≤ 0 (folding through the max pools would
// then be wrong; the check is made for every BatchNorm).
ExtractorBase FoldMagicPoint(const std::map<std::string, torch::Tensor>& tensors,
                             const std::string& source, double eps = 1e-5);

// Copies the base's tensors into `model`'s extractor. Every base tensor must
// exist in the model with the same shape (rcm::Error naming the key and both
// shapes otherwise; nothing is copied then). Runs under NoGradGuard.
void LoadExtractorBase(const ExtractorBase& base, RcmModelImpl& model);

}  // namespace rcm
