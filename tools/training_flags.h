// Flags that `rcm train` and `rcm train-descriptors` share: the schedule
// (TrainerOptions) and the synthetic pairs (HomographyPairOptions), declared
// once so that both commands spell and check them the same way.
#pragma once

#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "rcm/train/homography_pairs.h"
#include "rcm/train/photo_pack.h"
#include "rcm/train/trainer.h"
#include "rcm/util/check.h"

namespace rcm {

// A --size WxH flag: both sides positive; throws rcm::Error naming the flag
// otherwise. Shared by rcm train, train-descriptors, ceiling and synth-pairs.
inline void ParseSizeFlag(const std::string& size, int* width, int* height) {
  if (std::sscanf(size.c_str(), "%dx%d", width, height) != 2 || *width <= 0 || *height <= 0) {
    RCM_THROW("--size takes WxH, got '", size, "'");
  }
}

// The pair flags as given (--size WxH and the view ranges).
struct PairFlags {
  std::string size = "320x240";
  double max_scale = HomographyPairOptions().max_scale;
  double min_scale = HomographyPairOptions().min_scale;
  double max_rotation = HomographyPairOptions().max_rotation_deg;
  double max_perspective = HomographyPairOptions().max_perspective;

  // The options they give; throws rcm::Error naming the bad flag.
  HomographyPairOptions Parse() const {
    HomographyPairOptions pairs;
    ParseSizeFlag(size, &pairs.width, &pairs.height);
    pairs.max_scale = max_scale;
    pairs.min_scale = min_scale;
    pairs.max_rotation_deg = max_rotation;
    pairs.max_perspective = max_perspective;
    pairs.Check();
    return pairs;
  }
};

// The homography pairs of a photo pack's train and val splits (val null when
// the pack has no val photos), for --photos and --init-extractor as given:
// both must exist and the pack must hold training photos.
struct PackPairs {
  std::shared_ptr<HomographyPairSource> train, val;
  int64_t train_photos = 0, val_photos = 0;
};

inline PackPairs ReadPackPairs(const std::string& photos, const std::string& init_extractor,
                               const HomographyPairOptions& pairs) {
  RCM_CHECK(std::filesystem::exists(photos), "photo pack ", photos, " does not exist");
  RCM_CHECK(init_extractor.empty() || std::filesystem::exists(init_extractor),
            "--init-extractor ", init_extractor, " does not exist");
  const PhotoPack pack = ReadPhotoPack(photos);
  auto train_photos = std::make_shared<const PhotoPack>(pack.Split(PhotoSplit::kTrain));
  auto val_photos = std::make_shared<const PhotoPack>(pack.Split(PhotoSplit::kVal));
  RCM_CHECK(train_photos->size() > 0, "photo pack ", photos, " has no training photos");
  PackPairs out;
  out.train_photos = static_cast<int64_t>(train_photos->size());
  out.val_photos = static_cast<int64_t>(val_photos->size());
  out.train = std::make_shared<HomographyPairSource>(train_photos, pairs);
  if (out.val_photos > 0) out.val = std::make_shared<HomographyPairSource>(val_photos, pairs);
  return out;
}

inline Variant ParseVariantFlag(const std::string& name) {
  if (name == "rcm") return Variant::kRcm;
  if (name == "rcm-lite") return Variant::kRcmLite;
  RCM_THROW("--variant takes rcm or rcm-lite, got '", name, "'");
}

inline void AddPairFlags(CLI::App* cmd, PairFlags& p) {
  cmd->add_option("--size", p.size, "training image size WxH")->capture_default_str();
  cmd->add_option("--max-scale", p.max_scale, "largest scale change of the pairs")
      ->capture_default_str();
  cmd->add_option("--min-scale", p.min_scale,
                  "smallest scale change of the pairs (1: log-uniform up to --max-scale)")
      ->capture_default_str();
  cmd->add_option("--max-rotation", p.max_rotation, "in-plane rotation of each view, degrees")
      ->capture_default_str();
  cmd->add_option("--max-perspective", p.max_perspective,
                  "perspective of each view (corner shift as a share of the half-size)")
      ->capture_default_str();
}

// --init, --steps, --batch, --lr, --weight-decay, --warmup, --final-lr-ratio,
// --clip, --seed, --max-keypoints, --pad-keypoints, --init-extractor,
// --validate-every, --validation-pairs, --max-seconds, --workers, --device.
inline void AddScheduleFlags(CLI::App* cmd, TrainerOptions& t) {
  cmd->add_option("--init", t.init_weights, "initial weights (safetensors); default: random");
  cmd->add_option("--steps", t.steps, "optimizer updates in all")->capture_default_str();
  cmd->add_option("--batch", t.batch_size, "pairs per step")->capture_default_str();
  cmd->add_option("--lr", t.lr, "peak learning rate")->capture_default_str();
  cmd->add_option("--weight-decay", t.weight_decay, "AdamW weight decay")->capture_default_str();
  cmd->add_option("--warmup", t.warmup_steps, "linear warm-up steps")->capture_default_str();
  cmd->add_option("--final-lr-ratio", t.final_lr_ratio, "cosine floor as a share of --lr")
      ->capture_default_str();
  cmd->add_option("--clip", t.grad_clip_norm, "gradient norm clip (0: off)")
      ->capture_default_str();
  cmd->add_option("--seed", t.seed, "seed of the weights, data and sampling")
      ->capture_default_str();
  cmd->add_option("--max-keypoints", t.max_keypoints, "source keypoints per image")
      ->capture_default_str();
  cmd->add_option("--pad-keypoints", t.pad_keypoints_to,
                  "top keypoints up to this many with random points (0: off)")
      ->capture_default_str();
  cmd->add_option("--init-extractor", t.init_extractor,
                  "pretrained base (MagicPoint, SuperPoint or RCM extractor tensors, see rcm "
                  "import-base): its encoder and detector (and descriptor head) are loaded and "
                  "frozen");
  cmd->add_option("--validate-every", t.validate_every, "validate every N steps")
      ->capture_default_str();
  cmd->add_option("--validation-pairs", t.validation_pairs, "validation pairs")
      ->capture_default_str();
  cmd->add_option("--max-seconds", t.max_seconds, "stop (with a checkpoint) after this long")
      ->capture_default_str();
  cmd->add_option("--workers", t.workers, "data-loading threads")->capture_default_str();
  cmd->add_option("--device", t.device, "cpu, cuda, cuda:N")->capture_default_str();
}

}  // namespace rcm
