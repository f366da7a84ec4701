#include "rcm/model/config.h"

#include "rcm/util/check.h"

namespace rcm {

std::string VariantName(Variant variant) {
  return variant == Variant::kRcmLite ? "rcm-lite" : "rcm";
}

std::string PrecisionName(Precision precision) {
  return precision == Precision::kBFloat16 ? "bf16" : "fp32";
}

Precision ParsePrecision(const std::string& name) {
  if (name == "fp32") return Precision::kFloat32;
  if (name == "bf16") return Precision::kBFloat16;
  RCM_THROW("precision must be fp32 or bf16, got '", name, "'");
}

void InferenceOptions::SetPrecision(Precision precision) {
  extractor_precision = attention_linear_precision = attention_product_precision = precision;
}

bool InferenceOptions::AnyBFloat16() const {
  return extractor_precision == Precision::kBFloat16 ||
         attention_linear_precision == Precision::kBFloat16 ||
         attention_product_precision == Precision::kBFloat16;
}

void InferenceOptions::Check() const {
  RCM_CHECK(max_keypoints > 0, "max_keypoints must be positive, got ", max_keypoints);
  RCM_CHECK(keypoint_threshold >= 0 && keypoint_threshold < 1,
            "keypoint_threshold must be in [0, 1), got ", keypoint_threshold);
  RCM_CHECK(nms_radius >= 0, "nms_radius must be >= 0, got ", nms_radius);
  RCM_CHECK(remove_borders >= 0, "remove_borders must be >= 0, got ", remove_borders);
  RCM_CHECK(match_threshold >= 0 && match_threshold < 1, "match_threshold must be in [0, 1), got ",
            match_threshold);
  RCM_CHECK(peak_ratio > 0 && peak_ratio <= 1, "peak_ratio must be in (0, 1] (1: off), got ",
            peak_ratio);
  RCM_CHECK(attention_block_elements >= 0, "attention_block_elements must be >= 0");
  RCM_CHECK(encoder_strip_elements >= 0, "encoder_strip_elements must be >= 0");
}

}  // namespace rcm
