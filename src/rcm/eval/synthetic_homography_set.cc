#include "rcm/eval/synthetic_homography_set.h"

#include <torch/torch.h>

#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "rcm/util/check.h"

namespace rcm {
namespace fs = std::filesystem;

namespace {

// "v_synth_", "s_synth_", "i_synth_": HPatches' subset letter is the kind's initial.
std::string Prefix(SyntheticPairKind kind) {
  return SyntheticPairKindName(kind).substr(0, 1) + "_synth_";
}

// [1, H, W] float in [0, 1] -> 8-bit grey, rounded.
cv::Mat ToGray8(const torch::Tensor& image) {
  const auto u8 = (image.squeeze(0) * 255.0).round().clamp(0, 255).to(torch::kUInt8).contiguous();
  return cv::Mat(static_cast<int>(u8.size(0)), static_cast<int>(u8.size(1)), CV_8UC1,
                 u8.data_ptr<uint8_t>())
      .clone();
}

void WritePng(const fs::path& path, const cv::Mat& image) {
  RCM_CHECK(cv::imwrite(path.string(), image), "cannot write ", path.string());
}

void WriteMatrix(const fs::path& path, const torch::Tensor& H) {
  const auto h = H.to(torch::kDouble).contiguous();
  std::ofstream out(path);
  RCM_CHECK(out.good(), "cannot write ", path.string());
  char line[128];
  for (int r = 0; r < 3; ++r) {
    std::snprintf(line, sizeof(line), "%.17g %.17g %.17g\n", h[r][0].item<double>(),
                  h[r][1].item<double>(), h[r][2].item<double>());
    out << line;
  }
  RCM_CHECK(out.good(), "cannot write ", path.string());
}

// True when `dir` already holds a set (a set.json or a *_synth_* folder).
bool HoldsSet(const fs::path& dir) {
  if (fs::exists(dir / "set.json")) return true;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.is_directory() && e.path().filename().string().find("_synth_") != std::string::npos) {
      return true;
    }
  }
  return false;
}

}  // namespace

std::string SyntheticPairKindName(SyntheticPairKind kind) {
  switch (kind) {
    case SyntheticPairKind::kViewpoint:
      return "viewpoint";
    case SyntheticPairKind::kScale:
      return "scale";
    case SyntheticPairKind::kIllumination:
      return "illumination";
  }
  RCM_THROW("invalid SyntheticPairKind value ", static_cast<int>(kind));
}

SyntheticPairKind ParseSyntheticPairKind(const std::string& name) {
  if (name == "viewpoint") return SyntheticPairKind::kViewpoint;
  if (name == "scale") return SyntheticPairKind::kScale;
  if (name == "illumination") return SyntheticPairKind::kIllumination;
  RCM_THROW("unknown pair kind '", name, "' (expected viewpoint, scale or illumination)");
}

HomographyPairOptions SyntheticPairPreset(SyntheticPairKind kind, int width, int height) {
  HomographyPairOptions o;
  o.width = width;
  o.height = height;
  switch (kind) {
    case SyntheticPairKind::kViewpoint:
      // HPatches' viewpoint sequences: strong perspective, mild zoom.
      o.max_scale = 1.5;
      o.max_rotation_deg = 10;
      o.max_perspective = 0.3;
      break;
    case SyntheticPairKind::kScale:
      // What the view switcher and the many-to-one assignment are for.
      o.min_scale = 2.0;
      o.max_scale = 6.0;
      o.max_rotation_deg = 15;
      o.max_perspective = 0.1;
      break;
    case SyntheticPairKind::kIllumination:
      // Nearly the same view under a different exposure, contrast and noise.
      o.max_scale = 1.15;
      o.max_rotation_deg = 3;
      o.max_perspective = 0.03;
      o.max_translation = 0.1;
      o.photometric_options.max_gamma = 2.5;
      o.photometric_options.max_contrast = 0.5;
      o.photometric_options.max_brightness = 0.25;
      break;
  }
  o.Check();
  return o;
}

void SyntheticHomographySetOptions::Check() const {
  RCM_CHECK(count > 0, "count must be > 0, got ", count);
  RCM_CHECK(count <= 100000, "count must be <= 100000, got ", count);
  RCM_CHECK(min_photo_side >= 0, "min_photo_side must be >= 0, got ", min_photo_side);
  SyntheticPairPreset(kind, width, height);  // checks the size
}

SyntheticHomographySet WriteSyntheticHomographySet(const PhotoPack& photos, const fs::path& dir,
                                                   const SyntheticHomographySetOptions& options) {
  options.Check();
  HomographyPairOptions preset = SyntheticPairPreset(options.kind, options.width, options.height);
  auto usable = std::make_shared<PhotoPack>();
  usable->source = photos.source;
  SyntheticHomographySet out;
  for (const auto& p : photos.photos) {
    const int64_t side = std::min(p.pixels.size(0), p.pixels.size(1));
    if (side >= std::max<int64_t>(options.min_photo_side, preset.min_photo_side)) {
      usable->photos.push_back(p);
    } else {
      ++out.photos_skipped;
    }
  }
  RCM_CHECK(usable->size() > 0, "no photo", photos.source.empty() ? "" : " of " + photos.source,
            " has a shorter side of at least ", options.min_photo_side, " px (", photos.size(),
            " photos)");
  out.photos_used = usable->size();
  RCM_CHECK(!fs::exists(dir) || fs::is_directory(dir), "output ", dir.string(),
            " exists and is not a folder");
  fs::create_directories(dir);
  RCM_CHECK(options.force || !HoldsSet(dir), "output ", dir.string(),
            " already holds a synthetic set; pass --force to replace it");

  const HomographyPairSource source(usable, preset);
  nlohmann::ordered_json pairs = nlohmann::ordered_json::array();
  for (int i = 0; i < options.count; ++i) {
    // One generator per pair: pair i does not depend on the count.
    at::Generator g = at::detail::createCPUGenerator(options.seed * 1000003ULL +
                                                     static_cast<uint64_t>(options.kind) * 7919ULL +
                                                     static_cast<uint64_t>(i) * 104729ULL + 1);
    const int64_t index = i % usable->size();
    const GeneratedHomographyPair hp = source.Generate(index, g);
    char name[64];
    std::snprintf(name, sizeof(name), "%s%03d", Prefix(options.kind).c_str(), i);
    const fs::path seq = dir / name;
    fs::create_directories(seq);
    WritePng(seq / "1.png", ToGray8(hp.pair.image0));
    WritePng(seq / "2.png", ToGray8(hp.pair.image1));
    WriteMatrix(seq / "H_1_2", hp.pair.geometry.H_0to1);
    SyntheticHomographyPairInfo info{name, usable->photos[index].name, hp.info.scale};
    pairs.push_back({{"sequence", info.sequence}, {"photo", info.photo}, {"scale", info.scale}});
    out.pairs.push_back(std::move(info));
  }
  nlohmann::ordered_json j;
  j["format"] = "rcm.synthetic_homography_set";
  j["version"] = 1;
  j["kind"] = SyntheticPairKindName(options.kind);
  j["count"] = options.count;
  j["width"] = options.width;
  j["height"] = options.height;
  j["seed"] = options.seed;
  j["min_photo_side"] = options.min_photo_side;
  j["pack"] = photos.source;
  j["photos_used"] = out.photos_used;
  j["generator"] = source.Describe();
  j["pairs"] = pairs;
  std::ofstream f(dir / "set.json");
  f << j.dump(1) << "\n";
  RCM_CHECK(f.good(), "cannot write ", (dir / "set.json").string());
  return out;
}

}  // namespace rcm
