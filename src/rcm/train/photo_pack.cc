#include "rcm/train/photo_pack.h"

#include <nlohmann/json.hpp>

#include <map>

#include "rcm/io/safetensors.h"
#include "rcm/util/check.h"

namespace rcm {

namespace {

constexpr const char* kFormat = "rcm.photo_pack";

std::string PhotoKey(size_t i) { return "photo." + std::to_string(i); }

const std::string& Meta(const std::map<std::string, std::string>& metadata, const std::string& key,
                        const std::string& path) {
  const auto it = metadata.find(key);
  if (it == metadata.end()) RCM_THROW("photo pack ", path, " has no metadata field '", key, "'");
  return it->second;
}

std::vector<std::string> JsonStrings(const std::string& text, const std::string& key,
                                     const std::string& path) {
  try {
    return nlohmann::json::parse(text).get<std::vector<std::string>>();
  } catch (const std::exception& e) {
    RCM_THROW("photo pack ", path, ": metadata '", key, "' is not a JSON list of strings (",
              e.what(), ")");
  }
}

void CheckPixels(const torch::Tensor& t, const std::string& what) {
  RCM_CHECK(t.defined() && t.dim() == 2 && t.scalar_type() == torch::kUInt8, what,
            " must be an [H, W] uint8 tensor, got ",
            t.defined() ? t.sizes() : torch::IntArrayRef{}, " ",
            t.defined() ? std::string(c10::toString(t.scalar_type())) : std::string("undefined"));
  RCM_CHECK(t.size(0) > 0 && t.size(1) > 0, what, " is empty");
}

}  // namespace

std::string PhotoSplitName(PhotoSplit split) { return split == PhotoSplit::kVal ? "val" : "train"; }

PhotoSplit ParsePhotoSplit(const std::string& name) {
  if (name == "train") return PhotoSplit::kTrain;
  if (name == "val") return PhotoSplit::kVal;
  RCM_THROW("unknown photo split '", name, "' (expected train or val)");
}

PhotoSplit SplitForName(const std::string& name, double val_fraction, uint64_t seed) {
  RCM_CHECK(val_fraction >= 0 && val_fraction <= 1, "val_fraction must be in [0, 1], got ",
            val_fraction);
  // FNV-1a over the 8 seed bytes, then the name; a final avalanche (splitmix64)
  // so that nearby names and seeds spread over the whole range.
  uint64_t h = 1469598103934665603ull;
  auto mix = [&h](unsigned char c) {
    h ^= c;
    h *= 1099511628211ull;
  };
  for (int i = 0; i < 8; ++i) mix(static_cast<unsigned char>(seed >> (8 * i)));
  for (const char c : name) mix(static_cast<unsigned char>(c));
  h ^= h >> 30;
  h *= 0xbf58476d1ce4e5b9ull;
  h ^= h >> 27;
  h *= 0x94d049bb133111ebull;
  h ^= h >> 31;
  const double u = static_cast<double>(h >> 11) / 9007199254740992.0;  // [0, 1)
  return u < val_fraction ? PhotoSplit::kVal : PhotoSplit::kTrain;
}

PhotoPack PhotoPack::Split(PhotoSplit split) const {
  PhotoPack out;
  out.val_fraction = val_fraction;
  out.seed = seed;
  out.max_side = max_side;
  out.source = source;
  for (const auto& p : photos) {
    if (p.split == split) out.photos.push_back(p);
  }
  return out;
}

int64_t PhotoPack::PixelBytes() const {
  int64_t n = 0;
  for (const auto& p : photos) n += p.pixels.numel();
  return n;
}

PhotoPack ReadPhotoPack(const std::string& path) {
  const SafetensorsFile file = ReadSafetensors(path);
  const auto format_it = file.metadata.find("format");
  if (format_it == file.metadata.end() || format_it->second != kFormat) {
    RCM_THROW(path, " is not an rcm photo pack (metadata 'format' is not '", kFormat,
              "'; write one with `rcm pack`)");
  }
  const std::string& version = Meta(file.metadata, "version", path);
  if (version != std::to_string(kPhotoPackVersion)) {
    RCM_THROW("photo pack ", path, " has version ", version, ", this build reads version ",
              kPhotoPackVersion, "; repack it with `rcm pack`");
  }
  const auto names = JsonStrings(Meta(file.metadata, "names", path), "names", path);
  const auto folders = JsonStrings(Meta(file.metadata, "folders", path), "folders", path);
  const auto splits = JsonStrings(Meta(file.metadata, "splits", path), "splits", path);
  RCM_CHECK(folders.size() == names.size() && splits.size() == names.size(), "photo pack ", path,
            ": metadata lists ", names.size(), " names, ", folders.size(), " folders and ",
            splits.size(), " splits");
  RCM_CHECK(file.tensors.size() == names.size(), "photo pack ", path, " holds ",
            file.tensors.size(), " tensors but its metadata names ", names.size(), " photos");

  PhotoPack pack;
  pack.source = path;
  try {
    pack.val_fraction = std::stod(Meta(file.metadata, "val_fraction", path));
    pack.seed = std::stoull(Meta(file.metadata, "seed", path));
    pack.max_side = std::stoi(Meta(file.metadata, "max_side", path));
  } catch (const std::invalid_argument&) {
    RCM_THROW("photo pack ", path, ": val_fraction, seed or max_side is not a number");
  } catch (const std::out_of_range&) {
    RCM_THROW("photo pack ", path, ": val_fraction, seed or max_side is out of range");
  }
  pack.photos.reserve(names.size());
  for (size_t i = 0; i < names.size(); ++i) {
    const auto it = file.tensors.find(PhotoKey(i));
    if (it == file.tensors.end()) {
      RCM_THROW("photo pack ", path, " has no tensor ", PhotoKey(i), " (photo ", names[i], ")");
    }
    CheckPixels(it->second, "photo pack " + path + ": tensor " + PhotoKey(i));
    PackedPhoto photo;
    photo.name = names[i];
    photo.folder = folders[i];
    try {
      photo.split = ParsePhotoSplit(splits[i]);
    } catch (const Error& e) {
      RCM_THROW("photo pack ", path, ", photo ", names[i], ": ", e.what());
    }
    photo.pixels = it->second;
    pack.photos.push_back(std::move(photo));
  }
  return pack;
}

void WritePhotoPack(const std::string& path, const PhotoPack& pack) {
  RCM_CHECK(!pack.photos.empty(), "refusing to write an empty photo pack to ", path);
  std::map<std::string, torch::Tensor> tensors;
  nlohmann::json names = nlohmann::json::array(), folders = nlohmann::json::array(),
                 splits = nlohmann::json::array();
  for (size_t i = 0; i < pack.photos.size(); ++i) {
    const auto& p = pack.photos[i];
    CheckPixels(p.pixels, "photo " + p.name);
    tensors[PhotoKey(i)] = p.pixels;
    names.push_back(p.name);
    folders.push_back(p.folder);
    splits.push_back(PhotoSplitName(p.split));
  }
  std::map<std::string, std::string> metadata = {
      {"format", kFormat},
      {"version", std::to_string(kPhotoPackVersion)},
      {"names", names.dump()},
      {"folders", folders.dump()},
      {"splits", splits.dump()},
      {"val_fraction", std::to_string(pack.val_fraction)},
      {"seed", std::to_string(pack.seed)},
      {"max_side", std::to_string(pack.max_side)},
  };
  WriteSafetensors(path, tensors, metadata);
}

}  // namespace rcm
