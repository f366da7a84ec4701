// `rcm synth-pairs`: writes a fixed, seeded set of synthetic homography pairs
// from one split of a photo pack in the HPatches layout, for `rcm eval
// homography` (rcm/eval/synthetic_homography_set.h, docs/eval.md):
//   rcm synth-pairs --photos PACK --kind viewpoint|scale|illumination --output DIR
//                   [--split val] [--count 100] [--size 640x480] [--seed 0]
//                   [--min-photo-side 480] [--force]
#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

#include "rcm/eval/synthetic_homography_set.h"
#include "rcm/train/photo_pack.h"
#include "rcm/util/check.h"
#include "tools/commands.h"
#include "tools/training_flags.h"

namespace rcm {
namespace {

struct SynthPairsCommandOptions {
  std::string photos;
  std::string output;
  std::string kind;
  std::string split = "val";
  std::string size = "640x480";
  SyntheticHomographySetOptions set;
};

void RunSynthPairs(SynthPairsCommandOptions o) {
  o.set.kind = ParseSyntheticPairKind(o.kind);
  ParseSizeFlag(o.size, &o.set.width, &o.set.height);
  o.set.Check();
  RCM_CHECK(std::filesystem::exists(o.photos), "photo pack ", o.photos, " does not exist");
  const PhotoPack pack = ReadPhotoPack(o.photos).Split(ParsePhotoSplit(o.split));
  RCM_CHECK(pack.size() > 0, "photo pack ", o.photos, " has no ", o.split, " photos");
  const SyntheticHomographySet s = WriteSyntheticHomographySet(pack, o.output, o.set);
  std::cout << "wrote " << s.pairs.size() << " " << o.kind << " pairs (" << o.set.width << "x"
            << o.set.height << ", seed " << o.set.seed << ") from " << s.photos_used << " "
            << o.split << " photos of " << o.photos << " into " << o.output;
  if (s.photos_skipped > 0) {
    std::cout << "; skipped " << s.photos_skipped << " photos with a side below "
              << o.set.min_photo_side << " px";
  }
  std::cout << std::endl;
}

}  // namespace

void AddSynthPairsCommand(CLI::App& app) {
  auto o = std::make_shared<SynthPairsCommandOptions>();
  CLI::App* cmd = app.add_subcommand(kSynthPairsCommand.name, kSynthPairsCommand.description);
  cmd->add_option("--photos", o->photos, "photo pack (.safetensors, rcm pack)")->required();
  cmd->add_option("--kind", o->kind, "viewpoint, scale (2-6x) or illumination")->required();
  cmd->add_option("--output,-o", o->output, "folder of the set (one sequence folder per pair)")
      ->required();
  cmd->add_option("--split", o->split, "the pack's split to draw photos from (train or val)")
      ->capture_default_str();
  cmd->add_option("--count", o->set.count, "pairs")->capture_default_str();
  cmd->add_option("--size", o->size, "image size WxH (multiples of 16)")->capture_default_str();
  cmd->add_option("--seed", o->set.seed, "seed of every draw")->capture_default_str();
  cmd->add_option("--min-photo-side", o->set.min_photo_side,
                  "skip photos whose shorter side is below this (0: none)")
      ->capture_default_str();
  cmd->add_flag("--force", o->set.force, "replace a set already in --output");
  cmd->callback([o] { RunSynthPairs(*o); });
}

}  // namespace rcm
