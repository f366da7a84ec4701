#include "rcm/matching/matcher.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <vector>

#include "rcm/io/image.h"
#include "rcm/matching/feature_matcher.h"
#include "rcm/matching/learned_matchers.h"
#include "rcm/matching/overlap_zoom.h"
#include "rcm/matching/rotation_search.h"
#include "rcm/matching/scale_search.h"
#include "rcm/model/model_metadata.h"
#include "rcm/util/check.h"
#include "rcm/util/shared_library.h"

#ifndef RCM_MODELS_DIR
#define RCM_MODELS_DIR ""
#endif
#ifndef RCM_BUILD_LIBRARY_DIR
#define RCM_BUILD_LIBRARY_DIR ""
#endif
#ifndef RCM_INSTALLED_MODELS_DIR
#define RCM_INSTALLED_MODELS_DIR "../share/rcm/models"
#endif

namespace rcm {
namespace {

namespace fs = std::filesystem;

// The scale search `o` asks for, for MatcherOptions::Check and CreateMatcher.
ScaleSearchOptions ScaleSearchOf(const MatcherOptions& o) {
  ScaleSearchOptions s;
  s.factors = o.scale_search;
  s.below_matches = o.scale_search_below;
  s.shrink_source_only = IsRcm(o.method);
  // The search resizes before it shrinks; the matcher it wraps must not.
  if (!s.factors.empty()) s.resize_long_side = o.resize_long_side;
  return s;
}

bool IsDevice(const std::string& device) {
  if (device == "cpu" || device == "cuda") return true;
  if (device.rfind("cuda:", 0) != 0 || device.size() == 5) return false;
  for (std::size_t i = 5; i < device.size(); ++i) {
    if (device[i] < '0' || device[i] > '9') return false;
  }
  return true;
}

// Folders searched for shipped weights, in order: $RCM_MODELS_DIR; then, for
// an installed rcm, the models folder relative to this library's own folder
// (lib/ -> share/rcm/models: a prefix moved whole still finds its models); for
// the build tree (this library in build/lib), the source tree's models/.
std::vector<fs::path> ModelDirs() {
  std::vector<fs::path> dirs;
  if (const char* env = std::getenv("RCM_MODELS_DIR"); env != nullptr && *env != '\0') {
    dirs.emplace_back(env);
  }
  const fs::path library_dir =
      FolderOfSharedLibrary(reinterpret_cast<const void*>(&DefaultWeightsPath));
  std::error_code ec;
  const bool in_build_tree = *RCM_BUILD_LIBRARY_DIR != '\0' &&
                             fs::equivalent(library_dir, RCM_BUILD_LIBRARY_DIR, ec);
  if (in_build_tree && *RCM_MODELS_DIR != '\0') {
    dirs.emplace_back(RCM_MODELS_DIR);
  } else {
    dirs.push_back((library_dir / RCM_INSTALLED_MODELS_DIR).lexically_normal());
  }
  return dirs;
}

}  // namespace

MatcherMethod ParseMatcherMethod(const std::string& name) {
  if (name == "rcm") return MatcherMethod::kRcm;
  if (name == "rcm-lite") return MatcherMethod::kRcmLite;
  if (name == "sift") return MatcherMethod::kSift;
  if (name == "orb") return MatcherMethod::kOrb;
  if (name == "akaze") return MatcherMethod::kAkaze;
  if (name == "alike-n") return MatcherMethod::kAlikeN;
  if (name == "alike-l") return MatcherMethod::kAlikeL;
  RCM_THROW("unknown matcher method '", name,
            "' (expected rcm, rcm-lite, sift, orb, akaze, alike-n or alike-l)");
}

std::string MatcherMethodName(MatcherMethod method) {
  switch (method) {
    case MatcherMethod::kRcm:
      return "rcm";
    case MatcherMethod::kRcmLite:
      return "rcm-lite";
    case MatcherMethod::kSift:
      return "sift";
    case MatcherMethod::kOrb:
      return "orb";
    case MatcherMethod::kAkaze:
      return "akaze";
    case MatcherMethod::kAlikeN:
      return "alike-n";
    case MatcherMethod::kAlikeL:
      return "alike-l";
  }
  RCM_THROW("invalid MatcherMethod value ", static_cast<int>(method));
}

void MatcherOptions::Check() const {
  MatcherMethodName(method);  // throws on an out-of-range enum
  if (!IsDevice(device)) {
    RCM_THROW("MatcherOptions.device must be cpu, cuda or cuda:N, got '", device, "'");
  }
  if (threads < 0) RCM_THROW("MatcherOptions.threads must be >= 0, got ", threads);
  if (max_keypoints <= 0) {
    RCM_THROW("MatcherOptions.max_keypoints must be > 0, got ", max_keypoints);
  }
  if (match_threshold && !(*match_threshold >= 0.f && *match_threshold <= 1.f)) {
    RCM_THROW("MatcherOptions.match_threshold must be in [0, 1], got ", *match_threshold);
  }
  if (max_fine_std && (!(*max_fine_std >= 0.f) || !std::isfinite(*max_fine_std))) {
    RCM_THROW("MatcherOptions.max_fine_std must be >= 0 (0: keep every match), got ",
              *max_fine_std);
  }
  if (!(keypoint_threshold >= 0.f)) {
    RCM_THROW("MatcherOptions.keypoint_threshold must be >= 0, got ", keypoint_threshold);
  }
  if (resize_long_side < 0 || (resize_long_side > 0 && resize_long_side < 32)) {
    RCM_THROW("MatcherOptions.resize_long_side must be 0 (keep the size) or >= 32, got ",
              resize_long_side);
  }
  if (epipolar_band && !(std::isfinite(*epipolar_band) && *epipolar_band >= 0.f)) {
    RCM_THROW("MatcherOptions.epipolar_band (--epipolar-band) must be >= 0 px (0: off), got ",
              *epipolar_band);
  }
  if (peak_ratio && !(*peak_ratio > 0.f && *peak_ratio <= 1.f)) {
    RCM_THROW("MatcherOptions.peak_ratio (--peak-ratio) must be in (0, 1] (1: off), got ",
              *peak_ratio);
  }
  if (zoom_gap && !(*zoom_gap == 0.f || (std::isfinite(*zoom_gap) && *zoom_gap > 1.f))) {
    RCM_THROW("MatcherOptions.zoom_gap (--zoom-gap) must be 0 (off) or > 1, got ", *zoom_gap);
  }
  if (source_offset && !IsSourceOffset(*source_offset)) {
    RCM_THROW("MatcherOptions.source_offset (--source-offset) must be two numbers in [-1, 1], got ",
              (*source_offset)[0], ",", (*source_offset)[1]);
  }
  if (rotation_search_below && *rotation_search_below < 0) {
    RCM_THROW("MatcherOptions.rotation_search_below (--rotation-search-below) must be >= 0 ",
              "epipolar inliers (0: off), got ", *rotation_search_below);
  }
  if (max_features <= 0) RCM_THROW("MatcherOptions.max_features must be > 0, got ", max_features);
  // The search's own check, so that a bad factor fails here, before a model loads.
  ScaleSearchOf(*this).Check();
  if (precision != Precision::kFloat32 && precision != Precision::kBFloat16) {
    RCM_THROW("MatcherOptions.precision is out of range");
  }
  if (precision == Precision::kBFloat16 && IsRcm(method) && device != "cpu") {
    RCM_THROW("MatcherOptions.precision bf16 runs on the CPU only, got device '", device, "'");
  }
  if (!(ratio > 0.f && ratio <= 1.f)) {
    RCM_THROW("MatcherOptions.ratio must be in (0, 1], got ", ratio);
  }
}

bool IsRcm(MatcherMethod method) {
  return method == MatcherMethod::kRcm || method == MatcherMethod::kRcmLite;
}

Variant RcmVariant(MatcherMethod method) {
  RCM_CHECK(IsRcm(method), MatcherMethodName(method), " is not an RCM method");
  return method == MatcherMethod::kRcmLite ? Variant::kRcmLite : Variant::kRcm;
}

bool IsAlike(MatcherMethod method) {
  return method == MatcherMethod::kAlikeN || method == MatcherMethod::kAlikeL;
}

bool TakesWeights(MatcherMethod method) { return IsRcm(method) || IsAlike(method); }

std::string DefaultWeightsPath(MatcherMethod method) {
  if (IsAlike(method)) {
    const std::string file = MatcherMethodName(method) + ".safetensors";
    if (const char* shared = std::getenv("RCM_SHARED_DIR"); shared != nullptr && *shared != '\0') {
      const fs::path path = fs::path(shared) / "pretrained" / file;
      std::error_code ec;
      if (fs::is_regular_file(path, ec)) return path.string();
      RCM_THROW("ALIKE weights not found; pass --weights ../shared/pretrained/", file, " (no ",
                path.string(), ")");
    }
    RCM_THROW("ALIKE weights not found; pass --weights ../shared/pretrained/", file,
              " (or set RCM_SHARED_DIR to the folder holding pretrained/", file, ")");
  }
  if (!IsRcm(method)) return "";
  const char* file = method == MatcherMethod::kRcm ? "rcm.safetensors" : "rcm_lite.safetensors";
  std::string searched;
  for (const fs::path& dir : ModelDirs()) {
    const fs::path path = dir / file;
    std::error_code ec;
    if (fs::is_regular_file(path, ec)) return path.string();
    searched += (searched.empty() ? "" : ", ") + dir.string();
  }
  RCM_THROW("the shipped weights are missing; pass --weights FILE (no ", file, " in ", searched,
            ")");
}

cv::Mat ReadImageForMethod(const std::string& path, MatcherMethod method) {
  return IsAlike(method) ? ReadColorImage(path) : ReadGrayImage(path);
}

std::unique_ptr<Matcher> CreateMatcher(const MatcherOptions& options) {
  options.Check();
  MatcherOptions o = options;
  if (TakesWeights(o.method) && o.weights.empty()) o.weights = DefaultWeightsPath(o.method);
  // Unset: what the weights were validated with (RCM; the others have no such metadata).
  const Calibration calibrated =
      IsRcm(o.method) ? LearnedMatchers().read_calibration(o.weights) : Calibration{};
  OverlapZoomOptions zoom;
  zoom.gap = o.zoom_gap.value_or(calibrated.zoom_gap.value_or(0.f));
  RotationSearchOptions rotation;
  rotation.below_inliers =
      o.rotation_search_below.value_or(calibrated.rotation_search_below.value_or(0));
  ScaleSearchOptions search = ScaleSearchOf(o);
  // The outermost multi-pass matcher resizes (so that its shrunk or enlarged
  // images keep their size); the ones inside it must not.
  if (zoom.gap > 0) {
    zoom.resize_long_side = o.resize_long_side;
    if (IsRcm(o.method)) zoom.resize_stride = ModelConfig(RcmVariant(o.method)).size_multiple();
    search.resize_long_side = 0;
  }
  if (zoom.gap > 0 || !search.factors.empty()) o.resize_long_side = 0;
  std::unique_ptr<Matcher> matcher =
      TakesWeights(o.method) ? LearnedMatchers().create_matcher(o) : CreateFeatureMatcher(o);
  if (!search.factors.empty()) matcher = CreateScaleSearchMatcher(std::move(matcher), search);
  if (zoom.gap > 0) matcher = CreateOverlapZoomMatcher(std::move(matcher), zoom);
  // Outermost: each turn is a whole match of the chain inside (zoom, scale
  // search, resize), which sees image 1 turned.
  if (rotation.below_inliers > 0) {
    matcher = CreateRotationSearchMatcher(std::move(matcher), rotation);
  }
  return matcher;
}

}  // namespace rcm
