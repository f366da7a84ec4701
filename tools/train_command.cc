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
#include "rcm/eval/training_validation.h"
#include "rcm/geometry/homography.h"
#endif
#include "rcm/train/depth_pairs.h"
#include "rcm/train/homography_pairs.h"
#include "rcm/train/mixed_pairs.h"
#include "rcm/train/trainer.h"
#include "rcm/util/check.h"
#include "rcm/util/cpus.h"
#include "tools/commands.h"
#include "tools/training_flags.h"

namespace rcm {
namespace {

struct TrainCommandOptions {
  std::string photos;
  // Depth + pose pairs mixed into training (rcm pack --colmap-model or
  // --depth-pairs): each item is a depth pair with probability depth_share.
  std::vector<std::string> depth_packs;
  std::string depth_missing = "ignore";
  double depth_share = 0.3;
  int depth_max_side = DepthPairOptions().max_long_side;
  std::string export_f16;
  std::string variant = "rcm";
  PairFlags pairs;
  int threads = 2;
  std::string coarse_loss = "focal";
  // Real-data validation (OpenCV builds only).
  std::vector<std::string> real_homography;
  std::string real_pose_pairs, real_pose_images;
  int64_t real_every = 0;
  std::vector<std::string> real_baselines = {"orb", "akaze"};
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

// Homography accuracy on the synthetic pairs, and, when asked, the real-data
// benchmarks (rcm/eval/training_validation.h) in one extension.
ValidationExtension MakeValidation(const TrainCommandOptions& o) {
  ValidationExtension ext = HomographyAccuracy(3.0);
  if (o.real_homography.empty() && o.real_pose_pairs.empty()) return ext;
  RealDataValidationOptions r;
  for (const auto& d : o.real_homography) r.homography_dirs.emplace_back(d);
  r.pose_pairs = o.real_pose_pairs;
  r.pose_images = o.real_pose_images;
  r.every = o.real_every;
  r.baselines = o.real_baselines;
  ValidationExtension real = RealDataValidation(r, o.trainer.steps);
  ext.metric_names.insert(ext.metric_names.end(), real.metric_names.begin(),
                          real.metric_names.end());
  ext.evaluate_model = real.evaluate_model;
  ext.plotted = real.plotted;
  ext.plotted.push_back("hom_acc");
  ext.reference_lines = real.reference_lines;
  return ext;
}
#else
// Without OpenCV (a GPU machine's LibTorch build) there is no RANSAC: the
// validation reports matches, precision and switcher accuracy only.
ValidationExtension MakeValidation(const TrainCommandOptions& o) {
  RCM_CHECK(o.real_homography.empty() && o.real_pose_pairs.empty(),
            "real-data validation needs the OpenCV build of rcm");
  return {};
}
#endif

void RunTrain(TrainCommandOptions o) {
  torch::set_num_threads(ThreadsOrAllCpus(o.threads));
  TrainerOptions& t = o.trainer;
  t.variant = ParseVariantFlag(o.variant);
  const HomographyPairOptions pairs = o.pairs.Parse();
  if (o.coarse_loss == "nll") {
    t.loss.coarse_type = CoarseLossType::kNll;
  } else if (o.coarse_loss != "focal") {
    RCM_THROW("--coarse-loss takes focal or nll, got '", o.coarse_loss, "'");
  }
  t.Check();
  if (!o.export_f16.empty()) {
    const auto dir = std::filesystem::path(o.export_f16).parent_path();
    const bool in_run = !dir.empty() && std::filesystem::weakly_canonical(dir) ==
                                            std::filesystem::weakly_canonical(t.output_dir);
    RCM_CHECK(dir.empty() || in_run || std::filesystem::is_directory(dir),
              "cannot write --export-f16 ",
              o.export_f16, ": folder ", dir.string(), " does not exist");
  }
  RCM_CHECK(o.depth_share >= 0 && o.depth_share <= 1, "--depth-share takes a share in [0, 1], got ",
            o.depth_share);
  for (const auto& pack : o.depth_packs) {
    RCM_CHECK(std::filesystem::exists(pack), "--depth-pack ", pack, " does not exist");
  }
  RCM_CHECK(o.depth_missing == "ignore" || o.depth_missing == "dustbin",
            "--depth-missing takes ignore or dustbin, got '", o.depth_missing, "'");
  const PackPairs data = ReadPackPairs(o.photos, t.init_extractor, pairs);
  if (data.val == nullptr) {
    std::cerr << "rcm train: the pack has no val photos; no validation" << std::endl;
  }
  // Training pairs: the photo pack's homography pairs, mixed with depth pairs
  // when --depth-pack is given (images of any size: batches are zero-padded to
  // the largest, rcm/train/data_loader.h). Validation stays on the photos.
  std::shared_ptr<const PairSource> train = data.train;
  if (!o.depth_packs.empty()) {
    // Several packs (one per scene) are read into one set.
    DepthPairSet all;
    for (const auto& pack : o.depth_packs) {
      DepthPairSet one = ReadDepthPack(pack);
      for (auto& r : one.pairs) all.pairs.push_back(std::move(r));
      all.source += (all.source.empty() ? "" : " + ") + pack;
    }
    auto depth_set = std::make_shared<const DepthPairSet>(std::move(all));
    DepthPairOptions depth_options;
    depth_options.max_long_side = o.depth_max_side;
    depth_options.sparse_depth = o.depth_missing == "ignore";
    auto depth = std::make_shared<DepthPairSource>(depth_set, depth_options);
    train = std::make_shared<MixedPairSource>(data.train, depth, o.depth_share);
  }
  std::cerr << "rcm train: " << VariantName(t.variant) << ", " << train->Describe() << ", "
            << data.train_photos << " train / " << data.val_photos << " val photos, "
            << (t.freeze_extractor ? "base frozen" : "all parameters trained")
            << (t.init_extractor.empty() ? "" : ", base " + t.init_extractor) << std::endl;
  Trainer trainer(t, train, data.val, MakeValidation(o));
  std::cerr << "rcm train: base parts:";
  for (const auto& m : trainer.base_modules()) std::cerr << " " << m;
  std::cerr << (t.freeze_extractor ? " (frozen)" : "") << "; " << trainer.trained_parameters().size()
            << " parameter tensors trained" << std::endl;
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
  CLI::App* cmd = app.add_subcommand(kTrainCommand.name, kTrainCommand.description);
  // A flag given twice takes its last value, so that scripts (scripts/gpu_train.sh)
  // can set defaults that their callers override.
  cmd->option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  cmd->add_option("--photos", o->photos, "photo pack (.safetensors, see docs/training_data.md)")
      ->required();
  cmd->add_option("--depth-missing", o->depth_missing,
                  "with --depth-pack: source points without depth are ignored by the coarse "
                  "loss (ignore: sparse depth from a reconstruction) or sent to the dustbin "
                  "(dustbin: dense MVS depth, the reference)")
      ->capture_default_str();
  cmd->add_option("--depth-pack", o->depth_packs,
                  "depth + pose pairs mixed into training (rcm pack --colmap-model / "
                  "--depth-pairs; several packs: one set); validation stays on --photos")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  cmd->add_option("--depth-share", o->depth_share,
                  "with --depth-pack: share of training pairs drawn from it")
      ->capture_default_str();
  cmd->add_option("--depth-max-side", o->depth_max_side,
                  "with --depth-pack: depth pairs resized so the long side is at most this "
                  "(multiples of 16)")
      ->capture_default_str();
  cmd->add_option("--output", t.output_dir, "run folder (checkpoints, log.csv, loss_curve.svg)")
      ->required();
  cmd->add_option("--variant", o->variant, "rcm or rcm-lite")->capture_default_str();
  AddScheduleFlags(cmd, t);
  cmd->add_flag("--freeze-extractor,!--no-freeze-extractor", t.freeze_extractor,
                "freeze the base (encoder, detector, and the descriptor head unless the base "
                "lacks one; the paper) or train everything")
      ->capture_default_str();
  cmd->add_flag("--freeze-norm-statistics", t.freeze_norm_statistics,
                "BatchNorm layers keep their running statistics (eval mode) while the rest "
                "trains; at batch 1 they otherwise follow the last few pairs");
  cmd->add_option("--base-lr-ratio", t.base_lr_ratio,
                  "with --no-freeze-extractor: the base's learning rate as a share of --lr")
      ->capture_default_str();
  cmd->add_option("--freeze", t.frozen_prefixes,
                  "parameter-name prefixes that do not train either (e.g. gnn kenc assign: "
                  "train a new level under a fixed attention)")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  cmd->add_option("--coarse-loss", o->coarse_loss, "focal (the paper) or nll")
      ->capture_default_str();
  cmd->add_flag("--coarse-log-unclamped", t.loss.coarse_log_unclamped,
                "take the coarse loss's log at p, not at p clamped to 1e-6, so rows below the "
                "clamp keep their gradient (a sharp start: see docs/training.md)");
  cmd->add_option("--coarse-weight", t.loss.coarse_weight, "weight of the coarse loss in the total")
      ->capture_default_str();
  cmd->add_option("--fine-weight", t.loss.fine_weight, "weight of the fine loss in the total")
      ->capture_default_str();
  cmd->add_option("--switch-weight", t.loss.switch_weight, "weight of the switch loss in the total")
      ->capture_default_str();
  cmd->add_option("--detector-weight", t.loss.detector_weight,
                  "weight of the detector loss against corner labels (needs "
                  "--no-freeze-extractor; 0: the detector does not learn)")
      ->capture_default_str();
  cmd->add_option("--corner-threshold", t.detector_labels.relative_threshold,
                  "corner labels: response threshold relative to the image's strongest corner")
      ->capture_default_str();
  AddPairFlags(cmd, o->pairs);
  cmd->add_flag("--resume", t.resume, "continue the run in --output from its latest checkpoint");
  cmd->add_flag("--force", t.force, "replace the run in --output (deletes its checkpoints)");
  cmd->add_option("--checkpoint-every", t.checkpoint_every, "checkpoint every N steps")
      ->capture_default_str();
  cmd->add_option("--keep", t.keep_checkpoints, "checkpoints kept")->capture_default_str();
  cmd->add_option("--threads", o->threads, "LibTorch intra-op threads (0: one per CPU available)")
      ->capture_default_str();
  cmd->add_option_function<std::string>(
         "--precision", [trainer = &t](const std::string& p) { trainer->precision = ParsePrecision(p); },
         "fp32 (default) or bf16: each step's forward passes and losses under autocast to "
         "bfloat16 (weights, gradients and optimizer state stay float32; validation in fp32)")
      ->check(CLI::IsMember({"fp32", "bf16"}));
  cmd->add_option("--export-f16", o->export_f16, "write the final weights here (F16 safetensors)");
  cmd->add_option("--real-homography", o->real_homography,
                  "validate on these HPatches-layout folders too (as rcm eval homography)")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  cmd->add_option("--real-pose-pairs", o->real_pose_pairs,
                  "validate on this pose pairs file too (as rcm eval pose; needs --real-pose-images)");
  cmd->add_option("--real-pose-images", o->real_pose_images, "image root of --real-pose-pairs");
  cmd->add_option("--real-every", o->real_every,
                  "real-data validation at validation steps that are multiples of this (0: all)")
      ->capture_default_str();
  cmd->add_option("--real-baselines", o->real_baselines,
                  "OpenCV methods measured once on the real data, drawn as reference lines")
      ->delimiter(',')
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  cmd->callback([o] { RunTrain(*o); });
}

}  // namespace rcm
