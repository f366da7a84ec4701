// The descriptor stage (issue 18, "descriptors first"): before the paper's
// losses, the pre-attention descriptors train with a loss of their own
// (rcm/train/descriptor_losses.h) on homography pairs — (a) dual-softmax NLL
// on the ground-truth cells, (b) distillation from a teacher such as ALIKE,
// or both — while the switcher trains beside them (it reads cDa with the
// gradient stopped, so it does not disturb them). At the end the matcher is
// initialised from the result (rcm/train/matcher_init.h) with the temperature
// that matched best on the validation pairs, so the saved model matches
// before it has seen the paper's losses.
//
// What trains: the descriptor head (convDa, convDb), RCM-Lite's 1/16 level
// (conv5a, conv5b), lin0 … lin2 and merge_c, the switcher (convSa, convSb,
// scale) and the distillation map; with train_decoder also the rest of the
// decoder (conv6a … conv8b, up1 … up3). The pretrained base (encoder, detector)
// and everything after the descriptors stay as they are; the teacher runs
// without gradient.
//
// Source and target follow the ground-truth scale (the switch label), so the
// descriptors learn the many-to-one direction the matcher will see.
//
// Output folder: log.csv (a row per step, validation columns on validation
// steps), loss_curve.svg, model.safetensors (the whole RCM model, float32,
// matcher initialised), distill_map.safetensors (with distillation) and
// stage.json (options, chosen temperature, last validation).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "rcm/train/descriptor_losses.h"
#include "rcm/train/pair_source.h"
#include "rcm/train/trainer.h"

namespace rcm {

// A teacher: gray images [B, 1, H, W] in [0, 1] → its dense, L2-normalised
// descriptor map [B, D, H, W] at full resolution. Called without gradient.
using DescriptorTeacher = std::function<torch::Tensor(const torch::Tensor& images)>;

struct DescriptorStageOptions {
  // The schedule, model, base, data and output settings: variant,
  // init_weights, init_extractor, steps, batch_size, lr, weight_decay,
  // warmup_steps, final_lr_ratio, grad_clip_norm, seed, max_keypoints,
  // pad_keypoints_to, output_dir, force, validate_every, validation_pairs,
  // max_seconds, workers, prefetch, device, progress, progress_every (the
  // losses, fine sampling and resume fields are not used).
  TrainerOptions trainer;
  // (a) Weight of the dual-softmax NLL on the GT cells, and its temperature.
  double gt_weight = 1.0;
  double temperature = 0.1;
  // (b) Weight of the distillation loss (> 0 needs a teacher), its form, and
  // the teacher's channels (ALIKE: 128).
  double distill_weight = 0.0;
  DistillationLossType distill_type = DistillationLossType::kSquaredError;
  int64_t teacher_dim = 128;
  // merge_c's weights and bias are multiplied by this at the start when the
  // model is initialised at random (no init_weights). LibTorch's default
  // initialisation gives descriptors of norm ≈ 0.6, so the scores
  // S = d0·d1 / 16 / τ start within ±0.2 and the first few hundred steps only
  // grow the scale (measured: NLL 13 → 9.8 in 680 steps, 4 % of MNN matches in
  // the GT cell); ×8 starts them at norm ≈ 5, where a matching pair scores
  // about 10, LoFTR's range.
  double initial_descriptor_gain = 8.0;
  // Weight of the switcher's focal loss (spec §9).
  double switch_weight = 1.0;
  // The assignment temperatures measured at validation; the best (most
  // correct matches × precision) initialises the matcher.
  std::vector<double> assignment_temperatures = {0.1, 0.05, 0.03, 0.02, 0.01};
  // Coarse match threshold (spec §7).
  double match_threshold = 0.2;
  // > 0: draw this many training pairs once, run the frozen encoder and
  // detector (and the teacher) on them, and train on that cache: each step
  // then runs only the parts at 1/8 and coarser (the probe: seconds,
  // not minutes, per hundred steps). lin1 and lin2 then start at zero and
  // stay there (d1 and d2 are not computed), so the descriptors come from
  // cDa (and Lite's d4) alone; the paper's stage trains lin1/lin2 from zero.
  // 0: new pairs every step, the whole extractor run each time.
  int64_t cached_pairs = 0;
  // Without a cache: train the rest of the decoder too (conv6* … conv8*, up1 … up3: the maps
  // that lead to d2 and d1). Off: the encoder and decoder run without a graph
  // and only the descriptor head, Lite's 1/16 level, lin*, merge_c and the
  // switcher learn; d1 and d2 still enter the descriptors through lin2 and
  // lin1. Much cheaper per step: the backward skips the fine maps.
  bool train_decoder = false;
  // The matcher's proj after distillation: from the distillation map (true)
  // or the identity (false). Without distillation always the identity.
  bool proj_from_distillation = true;

  void Check() const;
};

// One step's figures.
struct DescriptorStepStats {
  int64_t step = 0;
  double lr = 0, loss = 0, loss_gt = 0, loss_distill = 0, loss_switch = 0, grad_norm = 0;
  double seconds = 0;
  int64_t gt_matches = 0;
};

// Validation on the fixed validation pairs, in the GT direction.
struct DescriptorValidation {
  int64_t pairs = 0;
  // Mutual nearest neighbours: per pair, share with the GT cell, share within a cell of it.
  double mnn_matches = 0, mnn_precision = 0, mnn_near = 0;
  double switch_accuracy = 0;                 // the switcher against the switch labels
  // Per assignment temperature: matches per pair and precision (correct cell),
  // with the identity proj, and (with distillation) with the distillation map.
  std::vector<double> assign_matches, assign_precision, assign_near;
  std::vector<double> mapped_matches, mapped_precision, mapped_near;
};

struct DescriptorStageResult {
  int64_t steps = 0;
  double seconds = 0;
  DescriptorValidation validation;  // at the end
  double chosen_temperature = 0;
  bool proj_from_distillation = false;
  std::string model_path;
};

class DescriptorTrainer {
 public:
  // Builds the model (init weights or random, then the base), the optimizer
  // and the output folder (refused when not empty, unless trainer.force).
  // `teacher` is required when distill_weight > 0.
  DescriptorTrainer(const DescriptorStageOptions& options, std::shared_ptr<const PairSource> train,
                    std::shared_ptr<const PairSource> validation,
                    DescriptorTeacher teacher = nullptr);
  ~DescriptorTrainer();

  // Trains to trainer.steps (or max_seconds), validating as set; then
  // initialises the matcher and writes the output files.
  DescriptorStageResult Run();

  DescriptorStepStats Step(const Batch& batch);
  DescriptorValidation Validate();

  RcmModel model() const { return model_; }
  const NamedParameters& trained_parameters() const { return trained_; }

 private:
  struct StageTargets;
  struct CachedPair;
  // A pair's keypoints and targets in the GT direction (and the teacher's
  // descriptors there, from its maps of image 0 and 1 when given).
  StageTargets Supervise(const ImageFeatures& f0, const ImageFeatures& f1,
                        const torch::Tensor& teacher0, const torch::Tensor& teacher1,
                        const PairGeometry& geometry, ImageSize valid0, ImageSize valid1, bool pad,
                        at::Generator generator);
  void BuildCache();
  void SetTrainMode();
  std::vector<std::string> CsvColumns() const;

  DescriptorStageOptions options_;
  torch::Device device_;
  std::shared_ptr<const PairSource> train_, validation_;
  DescriptorTeacher teacher_;
  RcmModel model_{nullptr};
  torch::nn::Conv1d distill_map_{nullptr};
  NamedParameters trained_;
  std::vector<std::string> frozen_modules_;
  std::unique_ptr<torch::optim::AdamW> optimizer_;
  int64_t step_ = 0;
  std::vector<TrainingPair> validation_cache_;
  std::vector<CachedPair> cache_;
};

}  // namespace rcm
