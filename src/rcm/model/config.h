// Model variants and inference settings (rcm-spec.md; defaults are the
// authors' test settings).
#pragma once

#include <string>

namespace rcm {

enum class Variant {
  kRcm,      // coarse stride 8, fine window 5
  kRcmLite,  // coarse stride 16, fine window 9, extra 1/16 decoder level
};

std::string VariantName(Variant variant);  // "rcm" / "rcm-lite"

// Number format of a part of the network's inference (issue 20). bfloat16
// runs that part's convolutions or matrix products on oneDNN's bf16 kernels
// (float32 accumulation, results rounded to bf16 and read back as float32);
// everything between them (softmax, normalisations, the detector's scores,
// the assignment, the fine stage) stays float32. CPU only.
enum class Precision {
  kFloat32,   // the authors' numerics
  kBFloat16,  // about 2x faster on CPUs with AVX-512 BF16 (docs/performance.md)
};

std::string PrecisionName(Precision precision);  // "fp32" / "bf16"
// "fp32" or "bf16"; throws rcm::Error naming the value otherwise.
Precision ParsePrecision(const std::string& name);

struct ModelConfig {
  Variant variant = Variant::kRcm;

  explicit ModelConfig(Variant v = Variant::kRcm) : variant(v) {}
  bool lite() const { return variant == Variant::kRcmLite; }
  // c: the stride of the dense (target) grid and the coarse matches.
  int coarse_stride() const { return lite() ? 16 : 8; }
  // w: side of the fine window, in stride-2 pixels.
  int fine_window() const { return lite() ? 9 : 5; }
  // Pixels from a coarse match to the fine window's edge: the fine offset in
  // [-1, 1]² times this is the refinement (spec §8: (w/2)·2, w/2 integer).
  double fine_reach() const { return (fine_window() / 2) * 2; }
  // Image sizes must be multiples of this (pooling depth of the U-Net).
  int size_multiple() const { return coarse_stride(); }
};

// Cells within this many (Chebyshev distance on the target grid) of a
// point's best cell are its own peak for InferenceOptions::peak_ratio: a
// point near a cell border shares its probability with the neighbours.
inline constexpr int kPeakRatioRadius = 1;

struct InferenceOptions {
  // Source keypoints kept, by score (2048 at test, 1024 in training).
  int max_keypoints = 2048;
  // Detector score threshold (strict >).
  float keypoint_threshold = 0.005f;
  // Non-maximum suppression radius in pixels.
  int nms_radius = 4;
  // Keypoints this close to the image border are dropped.
  int remove_borders = 4;
  // Coarse match probability threshold (strict >).
  float match_threshold = 0.2f;
  // The assignment's ratio test (Lowe's, on probabilities): a match is kept
  // only if no target cell more than kPeakRatioRadius cells from its best
  // holds more than this share of the best cell's probability. Repeated
  // fronts split a point's probability between look-alike cells; the
  // threshold alone cannot tell them (docs: models/MODEL_CARD.md, "Known
  // failures"). In (0, 1]; 1: off (the paper).
  float peak_ratio = 1.f;
  // Overrules the view switcher: image 0 is the source (switched is false;
  // switch_probs still report the switcher). The overlap zoom's second pass
  // keeps its first pass's source so: the switcher, shown a crop enlarged to
  // the source's scale, often picks the blurred crop, where the detector
  // finds few keypoints.
  bool keep_image0_source = false;
  // Attention is computed in query blocks so that one block's score matrix
  // holds at most this many floats (exact: softmax rows are independent);
  // on the CPU blocks are also at most 128 rows, one per thread at a time.
  // 0 computes each head's attention in one piece.
  long attention_block_elements = 16L << 20;
  // The encoder's two high-resolution blocks (conv1a–conv2b, spec §1) run in
  // horizontal strips with a halo, so that one strip's 64-channel
  // full-resolution map holds at most this many floats (exact: convolutions
  // are local; the halo rows are computed and dropped). 0: whole images.
  long encoder_strip_elements = 8L << 20;
  // Precision of the extractor's descriptor head and decoder convolutions
  // (the encoder and detector stay float32, so that the keypoints are
  // float32's: in bf16 they moved 7 % of the matches, docs/performance.md).
  Precision extractor_precision = Precision::kFloat32;
  // Precision of the attention layers' linears (q/k/v, outputs, feed-forward).
  Precision attention_linear_precision = Precision::kFloat32;
  // Precision of the attention's score (q·kᵀ) and value (softmax·v) products.
  Precision attention_product_precision = Precision::kFloat32;

  // Sets the three precisions above at once.
  void SetPrecision(Precision precision);
  // Whether any part runs in bfloat16.
  bool AnyBFloat16() const;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

}  // namespace rcm
