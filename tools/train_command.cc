// `rcm train --photos PACK --output DIR`: trains RCM or RCM-Lite on synthetic
// homography pairs from a packed photo set (rcm/train/photo_pack.h), with
// validation on the pack's val split every N steps; the core trainer
// (rcm/train/trainer.h) does the work, this file adds the OpenCV-side
// validation metric (homography accuracy by RANSAC) and the flags.
#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

#include <torch/torch.h>

#if RCM_WITH_OPENCV
#include "rcm/geometry/homography.h"
#endif
#include "rcm/train/homography_pairs.h"
#include "rcm/train/photo_pack.h"
#include "rcm/train/trainer.h"
#include "rcm/util/check.h"
#include "tools/commands.h"

namespace rcm {
namespace {

struct TrainCommandOptions {
  std::string photos;
  std::string export_f16;
  std::string variant = "rcm";
  std::string size = "320x240";
  double max_scale = HomographyPairOptions().max_scale;
  int threads = 2;
  TrainerOptions trainer;
};

#if RCM_WITH_OPENCV
// Homography accuracy (the paper's Table 4): share of validation pairs whose
// RANSAC homography from the predicted matches has a mean corner error below
// `threshold` px.
ValidationExtension HomographyAccuracy(double threshold) {
  ValidationExtension ext;
  ext.metric_names = {"hom_acc"};
  ext.evaluate = [threshold](const std::vector<ValidationPair>& pairs) {
    int64_t good = 0, counted = 0;
    for (const auto& p : pairs) {
      if (!p.geometry.has_homography()) continue;
      ++counted;
      const auto a = p.points0.to(torch::kDouble).contiguous();
      const auto b = p.points1.to(torch::kDouble).contiguous();
      std::vector<cv::Point2d> p0, p1;
      for (int64_t i = 0; i < a.size(0); ++i) {
        p0.emplace_back(a[i][0].item<double>(), a[i][1].item<double>());
        p1.emplace_back(b[i][0].item<double>(), b[i][1].item<double>());
      }
      const HomographyResult est = EstimateHomography(p0, p1);
      if (!est.success) continue;
      const auto H = p.geometry.H_0to1.to(torch::kDouble).cpu();
      cv::Matx33d gt;
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) gt(r, c) = H[r][c].item<double>();
      }
      const double err = CornerError(gt, est.H, static_cast<int>(p.size0.width),
                                     static_cast<int>(p.size0.height));
      if (err < threshold) ++good;
    }
    return std::map<std::string, double>{
        {"hom_acc", counted > 0 ? static_cast<double>(good) / counted : 0.0}};
  };
  return ext;
}
#else
// Without OpenCV (a GPU machine's LibTorch build) there is no RANSAC: the
// validation reports matches, precision and switcher accuracy only.
ValidationExtension HomographyAccuracy(double) { return {}; }
#endif

void RunTrain(TrainCommandOptions o) {
  if (o.threads > 0) torch::set_num_threads(o.threads);
  TrainerOptions& t = o.trainer;
  if (o.variant == "rcm") {
    t.variant = Variant::kRcm;
  } else if (o.variant == "rcm-lite") {
    t.variant = Variant::kRcmLite;
  } else {
    RCM_THROW("--variant takes rcm or rcm-lite, got '", o.variant, "'");
  }
  HomographyPairOptions pairs;
  if (std::sscanf(o.size.c_str(), "%dx%d", &pairs.width, &pairs.height) != 2 ||
      pairs.width <= 0 || pairs.height <= 0) {
    RCM_THROW("--size takes WxH, got '", o.size, "'");
  }
  pairs.max_scale = o.max_scale;
  pairs.Check();
  t.Check();
  if (!o.export_f16.empty()) {
    const auto dir = std::filesystem::path(o.export_f16).parent_path();
    const bool in_run = !dir.empty() && std::filesystem::weakly_canonical(dir) ==
                                            std::filesystem::weakly_canonical(t.output_dir);
    RCM_CHECK(dir.empty() || in_run || std::filesystem::is_directory(dir),
              "cannot write --export-f16 ",
              o.export_f16, ": folder ", dir.string(), " does not exist");
  }
  RCM_CHECK(std::filesystem::exists(o.photos), "photo pack ", o.photos, " does not exist");
  const PhotoPack pack = ReadPhotoPack(o.photos);
  auto train_photos = std::make_shared<const PhotoPack>(pack.Split(PhotoSplit::kTrain));
  auto val_photos = std::make_shared<const PhotoPack>(pack.Split(PhotoSplit::kVal));
  RCM_CHECK(train_photos->size() > 0, "photo pack ", o.photos, " has no training photos");
  auto train = std::make_shared<HomographyPairSource>(train_photos, pairs);
  std::shared_ptr<HomographyPairSource> val;
  if (val_photos->size() > 0) {
    val = std::make_shared<HomographyPairSource>(val_photos, pairs);
  } else {
    std::cerr << "rcm train: the pack has no val photos; no validation" << std::endl;
  }
  std::cerr << "rcm train: " << VariantName(t.variant) << ", " << train->Describe() << ", "
            << train_photos->size() << " train / " << val_photos->size() << " val photos, "
            << (t.freeze_extractor ? "extractor frozen" : "all parameters trained") << std::endl;
  Trainer trainer(t, train, val, HomographyAccuracy(3.0));
  const TrainResult r = trainer.Run();
  std::cerr << "rcm train: step " << r.last_step << "/" << t.steps << ", checkpoint "
            << r.last_checkpoint << std::endl;
  if (!o.export_f16.empty()) {
    trainer.ExportModel(o.export_f16);
    std::cerr << "rcm train: weights (F16) written to " << o.export_f16 << std::endl;
  }
}

}  // namespace

void AddTrainCommand(CLI::App& app) {
  auto o = std::make_shared<TrainCommandOptions>();
  TrainerOptions& t = o->trainer;
  CLI::App* cmd = app.add_subcommand(
      "train", "Train RCM / RCM-Lite on homography pairs from a photo pack (see rcm/train/trainer.h)");
  // A flag given twice takes its last value, so that scripts (scripts/gpu_train.sh)
  // can set defaults that their callers override.
  cmd->option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  cmd->add_option("--photos", o->photos, "photo pack (.safetensors, see docs/training_data.md)")
      ->required();
  cmd->add_option("--output", t.output_dir, "run folder (checkpoints, log.csv, loss_curve.svg)")
      ->required();
  cmd->add_option("--variant", o->variant, "rcm or rcm-lite")->capture_default_str();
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
  cmd->add_flag("--freeze-extractor,!--no-freeze-extractor", t.freeze_extractor,
                "freeze encoder, detector and descriptor head (the paper) or train everything")
      ->capture_default_str();
  cmd->add_option("--detector-weight", t.loss.detector_weight,
                  "weight of the detector loss against corner labels (needs "
                  "--no-freeze-extractor; 0: the detector does not learn)")
      ->capture_default_str();
  cmd->add_option("--corner-threshold", t.detector_labels.relative_threshold,
                  "corner labels: response threshold relative to the image's strongest corner")
      ->capture_default_str();
  cmd->add_option("--size", o->size, "training image size WxH")->capture_default_str();
  cmd->add_option("--max-scale", o->max_scale, "largest scale change of the pairs")
      ->capture_default_str();
  cmd->add_flag("--resume", t.resume, "continue the run in --output from its latest checkpoint");
  cmd->add_flag("--force", t.force, "replace the run in --output (deletes its checkpoints)");
  cmd->add_option("--checkpoint-every", t.checkpoint_every, "checkpoint every N steps")
      ->capture_default_str();
  cmd->add_option("--keep", t.keep_checkpoints, "checkpoints kept")->capture_default_str();
  cmd->add_option("--validate-every", t.validate_every, "validate every N steps")
      ->capture_default_str();
  cmd->add_option("--validation-pairs", t.validation_pairs, "validation pairs")
      ->capture_default_str();
  cmd->add_option("--max-seconds", t.max_seconds, "stop (with a checkpoint) after this long")
      ->capture_default_str();
  cmd->add_option("--workers", t.workers, "data-loading threads")->capture_default_str();
  cmd->add_option("--threads", o->threads, "LibTorch intra-op threads (0: library default)")
      ->capture_default_str();
  cmd->add_option("--device", t.device, "cpu, cuda, cuda:N")->capture_default_str();
  cmd->add_option("--export-f16", o->export_f16, "write the final weights here (F16 safetensors)");
  cmd->callback([o] { RunTrain(*o); });
}

}  // namespace rcm
