// The trainer (issue 4, "training engineering"): AdamW with linear warm-up
// then cosine decay, gradient clipping, seeded and resumable data, frozen or
// trainable extractor, checkpoints with exact resume, CSV log, progress bar,
// loss-curve SVG and validation every N steps (the paper's Table 4 metrics).
//
// Determinism: the initial weights come from torch::manual_seed(seed) (or a
// file); the batch of step s and every random draw of step s (keypoint
// top-up, fine-stage sampling, switch-pair sampling) come from generators
// seeded by (seed, s). So a run resumed from a checkpoint at step s repeats
// the uninterrupted run's losses exactly (same thread count and device).
//
// Layout of the output folder:
//   run.json              the options (a new run refuses a folder holding another run)
//   checkpoints/          step_<8 digits>.safetensors (last N) and `latest`
//   log.csv               one row per step (validation columns on validation steps)
//   loss_curve.svg        drawn from log.csv at every checkpoint and at the end
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "rcm/model/rcm_model.h"
#include "rcm/train/checkpoint.h"
#include "rcm/train/data_loader.h"
#include "rcm/train/forward.h"
#include "rcm/train/pair_source.h"
#include "rcm/train/training_log.h"

namespace rcm {

struct TrainerOptions {
  // Which network to train.
  Variant variant = Variant::kRcm;
  // Initial weights (safetensors, e.g. a detector pre-trained elsewhere);
  // empty: random initialisation seeded by `seed`.
  std::string init_weights;
  // A pretrained base for the extractor (rcm/model/extractor_base.h:
  // MagicPoint, SuperPoint or RCM layout), loaded over the initial weights:
  // the encoder and detector, and the descriptor head when the base has one.
  // These are then the "base" parts that freeze_extractor freezes (MagicPoint
  // has no descriptor head, so that head trains). Empty: the base parts are
  // the paper's SuperPoint set (encoder, detector, descriptor head).
  std::string init_extractor;
  // Random initialisation only: He-initialise the extractor's convolutions
  // (InitializeExtractorForTraining) instead of LibTorch's default.
  bool he_init = true;
  // Optimizer updates in all (a resumed run continues to this count).
  int64_t steps = 10000;
  // Pairs per step (the paper: 4).
  int batch_size = 4;
  // Peak learning rate (the paper: 2e-4 at batch 4).
  double lr = 2e-4;
  // AdamW's decoupled weight decay (LoFTR's trainer, which the authors'
  // builds on, uses 0.1).
  double weight_decay = 0.1;
  // AdamW betas and epsilon (PyTorch's defaults).
  double beta1 = 0.9, beta2 = 0.999, adam_eps = 1e-8;
  // Linear warm-up from lr/warmup_steps to lr over this many steps (the
  // paper: one epoch), then cosine decay to lr · final_lr_ratio at `steps`.
  int64_t warmup_steps = 500;
  double final_lr_ratio = 0.01;
  // Gradients are clipped to this global L2 norm; 0 disables clipping.
  double grad_clip_norm = 1.0;
  // Seeds the initial weights, the data and every random draw.
  uint64_t seed = 0;
  // Source keypoints per image (the paper's training: 1024), and the count
  // they are topped up to with random points of score 0 (0: no top-up).
  int max_keypoints = 1024;
  int pad_keypoints_to = 1024;
  // The paper's setting: the base parts (see init_extractor; by default the
  // SuperPoint encoder, detector and descriptor head, extractor.conv1a..conv4b,
  // convPa/Pb, convDa/Db) do not train; they get requires_grad false, so the
  // forward through them records no graph and the backward stops above them.
  // False fine-tunes everything.
  bool freeze_extractor = true;
  // With freeze_extractor false: the base parts' learning rate as a share of
  // the schedule's (e.g. 0.1 fine-tunes a pretrained encoder gently).
  double base_lr_ratio = 1.0;
  // BatchNorm layers (the decoder's up2/up3 and the view switcher's) keep
  // and use their running statistics while training (eval mode: no update
  // from each batch; their scale and shift still train). At batch 1 the
  // statistics otherwise follow the last few dozen pairs (six steps of rcm
  // adapt moved the decoder's running means by up to a quarter). False: the
  // paper's training, which updates them; rcm adapt on buddha was no better
  // with it, and a CPU step takes about 1.5x as long (docs/localization.md).
  bool freeze_norm_statistics = false;
  // Parameter-name prefixes that do not train either, besides the frozen
  // base: "gnn" freezes the attention, "extractor.up3" one decoder stage
  // (a prefix matches a whole name or a name continuing with '.'). For
  // training one part of a model (e.g. RCM-Lite's 1/16 level under an
  // attention transplanted from RCM) while the rest stays as it is. Each must
  // name at least one parameter of the model (checked by the Trainer).
  std::vector<std::string> frozen_prefixes;
  // The losses (focal coarse loss, fine and switch terms; spec §9; and the
  // detector term, which needs freeze_extractor false).
  LossOptions loss;
  // The detector's corner labels (used when loss.detector_weight > 0).
  DetectorLabelOptions detector_labels;
  // The fine stage's training-time sampling (predictions padded with GT).
  FineSamplingOptions fine_sampling;
  // Attention query blocks (see InferenceOptions).
  long attention_block_elements = InferenceOptions().attention_block_elements;
  // Coarse match threshold of the predicted matches (training and validation).
  float match_threshold = InferenceOptions().match_threshold;

  // Where the run lives (see the layout above); required.
  std::string output_dir;
  // Continue from output_dir/checkpoints/latest when there is one (a missing
  // or empty output_dir then starts a new run). Without `resume` an existing
  // run folder is refused unless `force` (which deletes its checkpoints and log).
  bool resume = false;
  bool force = false;
  // A checkpoint every N steps (and at the end); 0: only at the end.
  int64_t checkpoint_every = 1000;
  // Checkpoints kept (the newest N).
  int keep_checkpoints = 3;
  // Validation every N steps (and at the end) when a validation source is
  // given; 0: only at the end.
  int64_t validate_every = 1000;
  // Validation pairs (the first N items of the validation source, each drawn
  // once with a fixed generator; at most its size).
  int validation_pairs = 64;
  // A predicted match is correct when its target point lies within this many
  // pixels of the GT warp of its source point (the paper's precision: 3 px).
  double validation_precision_px = 3.0;
  // Stop (with a checkpoint) after this much training time in this process;
  // 0: no limit. For fixed wall-clock budgets (e.g. a GPU lease).
  double max_seconds = 0;
  // Data-loading threads and batches built ahead.
  int workers = 2;
  int prefetch = 4;
  // Device to train on ("cpu", "cuda", "cuda:1").
  std::string device = "cpu";
  // Mixed precision: kBFloat16 runs each step's forward passes and losses
  // under LibTorch's autocast to bfloat16 (convolutions, linears and products
  // in bf16: oneDNN on CPUs with AVX-512 BF16, or CUDA), with the assignment
  // and the fine heatmaps' softmaxes and the layer norms in float32; the
  // weights, gradients and AdamW's state stay float32, and validation runs in
  // float32.
  Precision precision = Precision::kFloat32;
  // Progress bar on stderr; off the terminal a line every N steps.
  bool progress = true;
  int progress_every = 10;

  void Check() const;
  // The options as JSON (for run.json and checkpoint metadata), and back.
  std::string ToJson() const;
  static TrainerOptions FromJson(const std::string& json);
  // The fields a resumed run must share with the checkpoint's run (all that
  // change the numbers; not steps, output, checkpoint/validation cadence,
  // workers, progress). Returns the first differing field's name, or "".
  std::string FirstIncompatibleField(const TrainerOptions& other) const;
};

// He initialisation (normal, fan-in, ReLU gain; zero biases) of every 2-D
// convolution of the extractor. LibTorch's default (kaiming-uniform with
// a = √5: variance 1/(3·fan_in)) shrinks the signal's variance about 6× per
// ReLU layer, and the SuperPoint encoder has no normalisation: after its 8
// convolutions the image is all but gone from the detector's and the
// descriptor head's input, and neither learns (measured: the detector loss
// stayed at its class-prior level for 400 steps). The paper starts from
// SuperPoint's trained weights and never meets this.
void InitializeExtractorForTraining(RcmModelImpl& model);

// The learning rate of update `step` (0-based): linear warm-up, then cosine
// decay from lr to lr · final_lr_ratio over the remaining steps.
double LearningRateAt(const TrainerOptions& options, int64_t step);

// One training step's figures.
struct StepStats {
  int64_t step = 0;  // updates done after this one
  double lr = 0;
  double loss = 0, loss_c = 0, loss_c_pos = 0, loss_c_neg = 0, loss_f = 0, loss_s = 0;
  double loss_d = 0;  // detector loss (0 unless loss.detector_weight > 0)
  double grad_norm = 0;  // global L2 norm before clipping
  double seconds = 0;    // wall time of the step (forward, losses, backward, update)
  // Its parts: ForwardCoarse; supervision, fine stage and losses; backward
  // and clipping; AdamW.
  double forward_seconds = 0, loss_seconds = 0, backward_seconds = 0, update_seconds = 0;
  int64_t pairs = 0;
  int64_t gt_matches = 0;  // coarse GT matches in the batch
  bool skipped = false;    // non-finite loss or gradient: no update
};

// One validation pair as predicted, in the caller's frame (CPU tensors).
struct ValidationPair {
  std::string name;
  PairGeometry geometry;       // ground truth
  ImageSize size0, size1;      // the images' sizes
  torch::Tensor points0, points1;  // [M, 2] predicted matches (x, y)
  torch::Tensor correct;       // [M] bool: within the precision threshold of the GT warp
  bool switched = false;       // the switcher's decision
  std::optional<bool> switch_gt;  // the switch label, when the pair has one
};

// Table-4 metrics over the validation pairs.
struct ValidationMetrics {
  int64_t pairs = 0;
  double mean_matches = 0;      // predicted matches per pair
  double precision = 0;         // share of all predicted matches within 3 px of the GT warp
  double switch_accuracy = 0;   // share of pairs with a switch label the switcher got right
  int64_t switch_pairs = 0;     // pairs with a switch label
  double loss = 0, loss_c = 0, loss_f = 0, loss_s = 0, loss_d = 0;  // validation losses (mean over pairs)
  std::map<std::string, double> extra;  // from the ValidationExtension
};

// Metrics the core cannot compute (e.g. homography accuracy with OpenCV's
// RANSAC): named up front (they become CSV columns "val_<name>"), computed
// from the predicted pairs at every validation.
struct ValidationExtension {
  std::vector<std::string> metric_names;
  std::function<std::map<std::string, double>(const std::vector<ValidationPair>&)> evaluate;
  // Metrics of the model itself (e.g. real-data benchmarks, run through the
  // same code as `rcm eval`), called at each validation with the model in
  // eval mode and the step; it may return only some of metric_names (or none,
  // to skip a step): the others stay empty in the CSV.
  std::function<std::map<std::string, double>(RcmModel model, int64_t step)> evaluate_model;
  // Metrics (of metric_names, values in [0, 1]) drawn in the loss curve's
  // validation panel, and dashed reference lines there (label, value).
  std::vector<std::string> plotted;
  std::vector<std::pair<std::string, double>> reference_lines;
};

struct TrainResult {
  int64_t first_step = 0;  // where this process started (> 0 when resumed)
  int64_t last_step = 0;   // updates done at the end
  std::vector<StepStats> steps;  // this process's steps
  std::optional<ValidationMetrics> last_validation;
  std::string last_checkpoint;
  bool stopped_by_time = false;
};

class Trainer {
 public:
  // Builds (or loads) the model and the optimizer, prepares the output
  // folder and, with `resume`, restores the latest checkpoint. Throws
  // rcm::Error on bad options, an empty source, a folder holding another run
  // (without resume/force), or a checkpoint of incompatible options;
  // nothing in the folder is changed before these checks pass.
  Trainer(const TrainerOptions& options, std::shared_ptr<const PairSource> train,
          std::shared_ptr<const PairSource> validation = nullptr,
          ValidationExtension extension = {});
  ~Trainer();

  // Trains from the current step to options.steps (or to `stop_at` when
  // given and smaller, or until max_seconds), with logging, validation and
  // checkpoints; always ends with a checkpoint. Stopping early does not
  // change the schedule (that is set by options.steps).
  TrainResult Run(std::optional<int64_t> stop_at = std::nullopt);

  // One update on `batch` (no logging or checkpoint); public for tests and
  // the benchmark.
  StepStats Step(const Batch& batch);

  // Validation on the fixed validation pairs (needs a validation source).
  ValidationMetrics Validate();

  // Writes a checkpoint of the current state; returns its path.
  std::string SaveCheckpointNow();
  // Writes the model's weights for inference (F16; metadata variant, step).
  void ExportModel(const std::string& path) const;

  RcmModel model() const { return model_; }
  int64_t step() const { return step_; }
  const TrainerOptions& options() const { return options_; }
  // The names of the parameters being trained.
  const NamedParameters& trained_parameters() const { return trained_; }
  // The extractor modules counted as the base (frozen or at base_lr_ratio).
  const std::vector<std::string>& base_modules() const { return base_modules_; }

 private:
  void PrepareOutput();
  void SetTrainMode();
  std::vector<std::string> CsvColumns() const;
  LossCurveOptions CurveOptions() const;

  TrainerOptions options_;
  torch::Device device_;
  std::shared_ptr<const PairSource> train_, validation_;
  ValidationExtension extension_;
  RcmModel model_{nullptr};
  NamedParameters trained_;
  std::vector<std::string> base_modules_;
  int base_group_ = -1;  // the optimizer's group of trained base parts, or -1
  std::unique_ptr<torch::optim::AdamW> optimizer_;
  std::unique_ptr<CheckpointDir> checkpoints_;
  int64_t step_ = 0;
  double elapsed_before_ = 0;  // training seconds of earlier processes
  double elapsed_ = 0;         // this process's training seconds
  std::vector<TrainingPair> validation_cache_;
};

}  // namespace rcm
