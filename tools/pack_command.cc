// `rcm pack`: packs a training set into one safetensors file that travels with
// the code to a machine without OpenCV (docs/training_data.md):
//   rcm pack PHOTO_DIR... --output train.pack.safetensors [--max-side N]
//            [--val-fraction 0.1] [--seed S] [--force]
//   rcm pack --depth-pairs INDEX.txt --output depth.pack.safetensors [--max-side N] [--force]
//   rcm pack --colmap-model MODEL_DIR --images IMAGES_DIR --output depth.pack.safetensors
//            [--depth sparse|dense] [--min-overlap 0.1] [--max-overlap 0.7]
//            [--max-pairs-per-image 10] [--max-side 640] [--allow-distortion] [--force]
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "rcm/packs/depth_pairs_reader.h"
#include "rcm/packs/photo_folder_pack.h"
#include "rcm/reconstruction/reconstruction_pairs.h"
#include "rcm/train/depth_pairs.h"
#include "rcm/util/check.h"
#include "tools/commands.h"

namespace rcm {
namespace {

struct PackCommandOptions {
  std::vector<std::string> folders;
  std::string depth_pairs;
  std::string depth_root;
  std::string output;
  int max_side = -1;  // -1: the mode's default
  PackPhotosOptions photos;
  std::string colmap_model, images;
  std::string depth_mode = ReconstructionDepthName(ReconstructionPairOptions().depth);
  ReconstructionPairOptions reconstruction;
};

std::string Megabytes(int64_t bytes) {
  char s[32];
  std::snprintf(s, sizeof(s), "%.1f MB", bytes / 1e6);
  return s;
}

// The depth pack's path (canonical), refused when it exists and --force is off.
std::filesystem::path DepthPackOutput(const PackCommandOptions& o) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(o.output, ec) && !o.photos.force) {
    RCM_THROW("output ", o.output, " exists; pass --force to replace it");
  }
  return fs::weakly_canonical(fs::absolute(o.output));
}

// Never writes over a file a pair was read from, even with --force.
void CheckNotAnInput(const DepthPairSet& set, const std::filesystem::path& out) {
  namespace fs = std::filesystem;
  for (const auto& r : set.pairs) {
    for (const auto& input : r.files) {
      RCM_CHECK(fs::weakly_canonical(fs::absolute(input)) != out,
                "refusing to write the pack over input file ", input);
    }
  }
}

void PackDepth(const PackCommandOptions& o) {
  namespace fs = std::filesystem;
  const auto out = DepthPackOutput(o);
  if (out == fs::weakly_canonical(fs::absolute(o.depth_pairs))) {
    RCM_THROW("refusing to write the pack over the index ", o.depth_pairs);
  }
  DepthIndexOptions index;
  index.root = o.depth_root;
  index.max_side = o.max_side < 0 ? 0 : o.max_side;
  const DepthPairSet set = ReadDepthPairsIndex(o.depth_pairs, index);
  CheckNotAnInput(set, out);
  WriteDepthPack(o.output, set);
  std::cout << "packed " << set.size() << " depth pairs from " << o.depth_pairs << " into "
            << o.output << " (" << Megabytes(static_cast<int64_t>(fs::file_size(o.output))) << ")"
            << std::endl;
}

void PackReconstruction(PackCommandOptions o) {
  namespace fs = std::filesystem;
  RCM_CHECK(!o.images.empty(), "--colmap-model needs --images (the folder of the model's images)");
  const auto out = DepthPackOutput(o);
  ReconstructionPairOptions& r = o.reconstruction;
  r.depth = ParseReconstructionDepth(o.depth_mode);
  if (o.max_side >= 0) r.max_side = o.max_side;
  const ReconstructionPairsResult result = PairsFromReconstruction(o.colmap_model, o.images, r);
  CheckNotAnInput(result.set, out);
  for (const char* f : {"cameras.txt", "images.txt", "points3D.txt"}) {
    RCM_CHECK(fs::weakly_canonical(fs::absolute(fs::path(o.colmap_model) / f)) != out,
              "refusing to write the pack over the model's ", f);
  }
  WriteDepthPack(o.output, result.set);
  std::vector<double> overlaps;
  for (const auto& p : result.pairs) overlaps.push_back(p.overlap);
  std::sort(overlaps.begin(), overlaps.end());
  char stats[160];
  std::snprintf(stats, sizeof(stats),
                "overlap min %.2f median %.2f max %.2f; %.1f%% of pixels with depth",
                overlaps.front(), overlaps[overlaps.size() / 2], overlaps.back(),
                100 * result.mean_valid_depth);
  std::cout << "packed " << result.set.size() << " depth pairs (" << result.images_used << " of "
            << result.images << " images, " << ReconstructionDepthName(r.depth)
            << " depth, long side " << r.max_side << "; " << stats << ") from " << o.colmap_model
            << " into " << o.output << " ("
            << Megabytes(static_cast<int64_t>(fs::file_size(o.output))) << ")" << std::endl;
}

void RunPack(PackCommandOptions o) {
  if (!o.colmap_model.empty()) {
    RCM_CHECK(o.folders.empty() && o.depth_pairs.empty(),
              "give one of photo folders, --depth-pairs or --colmap-model");
    PackReconstruction(o);
    return;
  }
  RCM_CHECK(o.images.empty(), "--images goes with --colmap-model");
  if (!o.depth_pairs.empty()) {
    RCM_CHECK(o.folders.empty(), "give either photo folders or --depth-pairs, not both");
    PackDepth(o);
    return;
  }
  RCM_CHECK(!o.folders.empty(), "give at least one photo folder (or --depth-pairs INDEX)");
  if (o.max_side >= 0) o.photos.max_side = o.max_side;
  const PackSummary s = PackPhotoFolders(o.folders, o.output, o.photos, &std::cerr);
  std::cout << "packed " << s.photos << " photos (" << s.train << " train, " << s.val << " val; "
            << s.resized << " shrunk to long side " << o.photos.max_side << ") from "
            << o.folders.size() << " folder(s) into " << o.output << " (" << Megabytes(s.file_bytes)
            << ")";
  if (s.skipped > 0) std::cout << "; skipped " << s.skipped << " unreadable photo(s)";
  std::cout << std::endl;
}

}  // namespace

void AddPackCommand(CLI::App& app) {
  auto o = std::make_shared<PackCommandOptions>();
  CLI::App* cmd = app.add_subcommand(kPackCommand.name, kPackCommand.description);
  cmd->add_option("folders", o->folders, "Photo folders, read recursively");
  cmd->add_option("--output,-o", o->output, "The pack to write (.safetensors)")->required();
  cmd->add_option("--max-side", o->max_side,
                  "Shrink so the long side is at most this (photos: default " +
                      std::to_string(PackPhotosOptions{}.max_side) +
                      "; depth pairs: default 0 = keep; --colmap-model: default " +
                      std::to_string(ReconstructionPairOptions{}.max_side) + ")");
  cmd->add_option("--val-fraction", o->photos.val_fraction,
                  "Share of photos in the validation split (seeded hash of the name)")
      ->capture_default_str();
  cmd->add_option("--seed", o->photos.seed, "Seed of the split")->capture_default_str();
  cmd->add_flag("--force", o->photos.force, "Replace an existing output file");
  cmd->add_option("--depth-pairs", o->depth_pairs,
                  "Pack depth + pose pairs from this index file instead of photos");
  cmd->add_option("--depth-root", o->depth_root,
                  "Folder the index's relative paths start from (default: the index's folder)");
  ReconstructionPairOptions& r = o->reconstruction;
  cmd->add_option("--colmap-model", o->colmap_model,
                  "Pack depth + pose pairs from this COLMAP text model folder (cameras.txt, "
                  "images.txt, points3D.txt; e.g. rcm sfm's OUTPUT/sparse)");
  cmd->add_option("--images", o->images, "With --colmap-model: the folder of the model's images");
  cmd->add_option("--depth", o->depth_mode,
                  "With --colmap-model: depth maps from the model's points, sparse (splats) or "
                  "dense (Delaunay triangles)")
      ->capture_default_str();
  cmd->add_option("--min-overlap", r.min_overlap,
                  "With --colmap-model: least overlap of a pair (shared 3-D points / fewer "
                  "points of the two images)")
      ->capture_default_str();
  cmd->add_option("--max-overlap", r.max_overlap, "With --colmap-model: largest overlap of a pair")
      ->capture_default_str();
  cmd->add_option("--max-pairs-per-image", r.max_pairs_per_image,
                  "With --colmap-model: pairs each image takes part in at most")
      ->capture_default_str();
  cmd->add_option("--max-triangle-edge", r.max_triangle_edge,
                  "With --colmap-model --depth dense: longest triangle edge filled (px at the "
                  "model's image size)")
      ->capture_default_str();
  cmd->add_flag("--allow-distortion", r.allow_distortion,
                "With --colmap-model: accept cameras with distortion above " +
                    std::to_string(r.max_distortion) + " (it is ignored all the same)");
  cmd->callback([o] { RunPack(*o); });
}

}  // namespace rcm
