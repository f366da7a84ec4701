#include "rcm/train/trainer.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include <ATen/autocast_mode.h>
#include <nlohmann/json.hpp>

#include "rcm/io/safetensors.h"
#include "rcm/model/extractor_base.h"
#include "rcm/util/check.h"
#include "rcm/util/text_file.h"

namespace rcm {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

// LibTorch's autocast to bfloat16 on `device` for one scope (as Python's
// torch.autocast): the previous state comes back at its end, and the cast
// weights are dropped when the outermost scope closes. Inactive when
// `enabled` is false.
class BFloat16Autocast {
 public:
  BFloat16Autocast(bool enabled, const torch::Device& device)
      : enabled_(enabled), cuda_(device.is_cuda()) {
    if (!enabled_) return;
    was_enabled_ = cuda_ ? at::autocast::is_enabled() : at::autocast::is_cpu_enabled();
    was_dtype_ = cuda_ ? at::autocast::get_autocast_gpu_dtype()
                       : at::autocast::get_autocast_cpu_dtype();
    if (cuda_) {
      at::autocast::set_autocast_gpu_dtype(at::kBFloat16);
      at::autocast::set_enabled(true);
    } else {
      at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
      at::autocast::set_cpu_enabled(true);
    }
    at::autocast::increment_nesting();
  }
  ~BFloat16Autocast() {
    if (!enabled_) return;
    if (at::autocast::decrement_nesting() == 0) at::autocast::clear_cache();
    if (cuda_) {
      at::autocast::set_enabled(was_enabled_);
      at::autocast::set_autocast_gpu_dtype(was_dtype_);
    } else {
      at::autocast::set_cpu_enabled(was_enabled_);
      at::autocast::set_autocast_cpu_dtype(was_dtype_);
    }
  }
  BFloat16Autocast(const BFloat16Autocast&) = delete;
  BFloat16Autocast& operator=(const BFloat16Autocast&) = delete;

 private:
  bool enabled_, cuda_;
  bool was_enabled_ = false;
  at::ScalarType was_dtype_ = at::kBFloat16;
};

// Whether `name` (a state-dict key) is `prefix` or continues it past a '.'.
bool HasPrefix(const std::string& name, const std::string& prefix) {
  return name.rfind(prefix, 0) == 0 && (name.size() == prefix.size() || name[prefix.size()] == '.');
}

// Whether `name` (a state-dict key) belongs to one of the extractor `modules`.
bool IsInModules(const std::string& name, const std::vector<std::string>& modules) {
  for (const auto& m : modules) {
    if (HasPrefix(name, "extractor." + m)) return true;
  }
  return false;
}

// The paper's base: SuperPoint's encoder, detector and descriptor head.
std::vector<std::string> PaperBaseModules() {
  std::vector<std::string> m = kBaseEncoderDetectorModules;
  m.insert(m.end(), kBaseDescriptorModules.begin(), kBaseDescriptorModules.end());
  return m;
}

Variant ParseVariant(const std::string& name) {
  if (name == "rcm") return Variant::kRcm;
  if (name == "rcm-lite") return Variant::kRcmLite;
  RCM_THROW("unknown variant '", name, "' (rcm or rcm-lite)");
}

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path);
  RCM_CHECK(in.good(), "cannot read ", path.string());
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

void TrainerOptions::Check() const {
  RCM_CHECK(steps >= 0, "steps must be >= 0, got ", steps);
  RCM_CHECK(batch_size >= 1, "batch_size must be >= 1, got ", batch_size);
  RCM_CHECK(lr > 0 && std::isfinite(lr), "lr must be > 0, got ", lr);
  RCM_CHECK(weight_decay >= 0, "weight_decay must be >= 0, got ", weight_decay);
  RCM_CHECK(beta1 >= 0 && beta1 < 1 && beta2 >= 0 && beta2 < 1, "AdamW betas must be in [0, 1)");
  RCM_CHECK(adam_eps > 0, "adam_eps must be > 0, got ", adam_eps);
  RCM_CHECK(warmup_steps >= 0, "warmup_steps must be >= 0, got ", warmup_steps);
  RCM_CHECK(final_lr_ratio >= 0 && final_lr_ratio <= 1, "final_lr_ratio must be in [0, 1], got ",
            final_lr_ratio);
  RCM_CHECK(grad_clip_norm >= 0, "grad_clip_norm must be >= 0, got ", grad_clip_norm);
  RCM_CHECK(max_keypoints >= 1, "max_keypoints must be >= 1, got ", max_keypoints);
  RCM_CHECK(pad_keypoints_to >= 0 && pad_keypoints_to <= max_keypoints,
            "pad_keypoints_to must be in [0, max_keypoints], got ", pad_keypoints_to);
  loss.Check();
  RCM_CHECK(loss.detector_weight == 0 || !freeze_extractor,
            "a detector loss weight > 0 trains the detector, which freeze_extractor freezes");
  RCM_CHECK(base_lr_ratio > 0 && std::isfinite(base_lr_ratio),
            "base_lr_ratio must be > 0, got ", base_lr_ratio);
  for (const auto& p : frozen_prefixes) {
    RCM_CHECK(!p.empty() && p.front() != '.' && p.back() != '.',
              "a frozen prefix must be a parameter name or its start up to a '.', got '", p, "'");
  }
  detector_labels.Check();
  fine_sampling.Check();
  RCM_CHECK(attention_block_elements >= 0, "attention_block_elements must be >= 0");
  RCM_CHECK(match_threshold >= 0 && match_threshold < 1, "match_threshold must be in [0, 1)");
  RCM_CHECK(!output_dir.empty(), "an output folder is required");
  RCM_CHECK(checkpoint_every >= 0, "checkpoint_every must be >= 0, got ", checkpoint_every);
  RCM_CHECK(keep_checkpoints >= 1, "keep_checkpoints must be >= 1, got ", keep_checkpoints);
  RCM_CHECK(validate_every >= 0, "validate_every must be >= 0, got ", validate_every);
  RCM_CHECK(validation_pairs >= 1, "validation_pairs must be >= 1, got ", validation_pairs);
  RCM_CHECK(validation_precision_px > 0, "validation_precision_px must be > 0");
  RCM_CHECK(max_seconds >= 0, "max_seconds must be >= 0, got ", max_seconds);
  RCM_CHECK(workers >= 0, "workers must be >= 0, got ", workers);
  RCM_CHECK(prefetch >= 1, "prefetch must be >= 1, got ", prefetch);
  RCM_CHECK(progress_every >= 1, "progress_every must be >= 1, got ", progress_every);
  try {
    (void)torch::Device(device);
  } catch (const std::exception&) {
    RCM_THROW("bad device '", device, "' (cpu, cuda, cuda:N)");
  }
}

namespace {

// Every plain field of TrainerOptions once, under its JSON group ("" for the
// top level) and key, for ToJson and FromJson alike. (The enums, variant,
// precision and loss.coarse_type, are converted by name in those functions.)
template <typename Options, typename Visit>
void ForEachJsonField(Options& o, Visit&& field) {
  field("", "init_weights", o.init_weights);
  field("", "init_extractor", o.init_extractor);
  field("", "he_init", o.he_init);
  field("", "steps", o.steps);
  field("", "batch_size", o.batch_size);
  field("", "lr", o.lr);
  field("", "weight_decay", o.weight_decay);
  field("", "beta1", o.beta1);
  field("", "beta2", o.beta2);
  field("", "adam_eps", o.adam_eps);
  field("", "warmup_steps", o.warmup_steps);
  field("", "final_lr_ratio", o.final_lr_ratio);
  field("", "grad_clip_norm", o.grad_clip_norm);
  field("", "seed", o.seed);
  field("", "max_keypoints", o.max_keypoints);
  field("", "pad_keypoints_to", o.pad_keypoints_to);
  field("", "freeze_extractor", o.freeze_extractor);
  field("", "base_lr_ratio", o.base_lr_ratio);
  field("", "frozen_prefixes", o.frozen_prefixes);
  field("", "freeze_norm_statistics", o.freeze_norm_statistics);
  field("loss", "focal_alpha", o.loss.focal_alpha);
  field("loss", "focal_gamma", o.loss.focal_gamma);
  field("loss", "probability_epsilon", o.loss.probability_epsilon);
  field("loss", "coarse_log_unclamped", o.loss.coarse_log_unclamped);
  field("loss", "coarse_pos_weight", o.loss.coarse_pos_weight);
  field("loss", "coarse_neg_weight", o.loss.coarse_neg_weight);
  field("loss", "switch_gamma", o.loss.switch_gamma);
  field("loss", "coarse_weight", o.loss.coarse_weight);
  field("loss", "fine_weight", o.loss.fine_weight);
  field("loss", "switch_weight", o.loss.switch_weight);
  field("loss", "detector_weight", o.loss.detector_weight);
  field("detector_labels", "image_sigma", o.detector_labels.image_sigma);
  field("detector_labels", "window_sigma", o.detector_labels.window_sigma);
  field("detector_labels", "relative_threshold", o.detector_labels.relative_threshold);
  field("detector_labels", "absolute_threshold", o.detector_labels.absolute_threshold);
  field("detector_labels", "nms_radius", o.detector_labels.nms_radius);
  field("detector_labels", "border", o.detector_labels.border);
  field("detector_labels", "cell", o.detector_labels.cell);
  field("fine_sampling", "max_ratio", o.fine_sampling.max_ratio);
  field("fine_sampling", "min_gt_pad", o.fine_sampling.min_gt_pad);
  field("", "attention_block_elements", o.attention_block_elements);
  field("", "match_threshold", o.match_threshold);
  field("", "output_dir", o.output_dir);
  field("", "checkpoint_every", o.checkpoint_every);
  field("", "keep_checkpoints", o.keep_checkpoints);
  field("", "validate_every", o.validate_every);
  field("", "validation_pairs", o.validation_pairs);
  field("", "validation_precision_px", o.validation_precision_px);
  field("", "max_seconds", o.max_seconds);
  field("", "workers", o.workers);
  field("", "prefetch", o.prefetch);
  field("", "device", o.device);
}

}  // namespace

std::string TrainerOptions::ToJson() const {
  Json j;
  j["variant"] = VariantName(variant);
  j["loss"]["coarse_type"] = loss.coarse_type == CoarseLossType::kNll ? "nll" : "focal";
  j["precision"] = PrecisionName(precision);
  ForEachJsonField(*this, [&j](const char* group, const char* key, const auto& value) {
    (*group != 0 ? j[group][key] : j[key]) = value;
  });
  return j.dump(2);
}

TrainerOptions TrainerOptions::FromJson(const std::string& text) {
  Json j;
  try {
    j = Json::parse(text);
  } catch (const std::exception& e) {
    RCM_THROW("cannot parse trainer options: ", e.what());
  }
  TrainerOptions o;
  try {
    if (j.contains("variant")) o.variant = ParseVariant(j.at("variant").get<std::string>());
    if (j.contains("precision")) {
      o.precision = ParsePrecision(j.at("precision").get<std::string>());
    }
    if (j.contains("loss") && j.at("loss").contains("coarse_type")) {
      o.loss.coarse_type =
          j.at("loss").at("coarse_type") == "nll" ? CoarseLossType::kNll : CoarseLossType::kFocal;
    }
    // Absent fields keep their defaults (files from older versions).
    ForEachJsonField(o, [&j](const char* group, const char* key, auto& value) {
      const Json* obj = &j;
      if (*group != 0) obj = j.contains(group) ? &j.at(group) : nullptr;
      if (obj != nullptr && obj->contains(key)) {
        value = obj->at(key).get<std::decay_t<decltype(value)>>();
      }
    });
  } catch (const nlohmann::json::exception& e) {
    RCM_THROW("bad trainer options: ", e.what());
  }
  return o;
}

std::string TrainerOptions::FirstIncompatibleField(const TrainerOptions& other) const {
  Json a = Json::parse(ToJson()), b = Json::parse(other.ToJson());
  // init_extractor is free (its path may differ on another machine); which
  // parts it makes the base is checked through the optimizer state on resume.
  for (const char* free : {"steps", "output_dir", "init_weights", "init_extractor", "checkpoint_every",
                           "keep_checkpoints", "validate_every", "validation_pairs",
                           "validation_precision_px", "max_seconds", "workers", "prefetch",
                           "device"}) {
    a.erase(free);
    b.erase(free);
  }
  for (auto it = a.begin(); it != a.end(); ++it) {
    if (!b.contains(it.key()) || b.at(it.key()) != it.value()) return it.key();
  }
  for (auto it = b.begin(); it != b.end(); ++it) {
    if (!a.contains(it.key())) return it.key();
  }
  return "";
}

void InitializeExtractorForTraining(RcmModelImpl& model) {
  torch::NoGradGuard no_grad;
  for (const auto& m : model.extractor->modules(/*include_self=*/false)) {
    if (auto* conv = m->as<torch::nn::Conv2dImpl>()) {
      torch::nn::init::kaiming_normal_(conv->weight, 0.0, torch::kFanIn, torch::kReLU);
      if (conv->bias.defined()) conv->bias.zero_();
    }
  }
}

double LearningRateAt(const TrainerOptions& o, int64_t step) {
  if (step < o.warmup_steps) return o.lr * static_cast<double>(step + 1) / o.warmup_steps;
  const double floor = o.lr * o.final_lr_ratio;
  const int64_t span = o.steps - o.warmup_steps;
  if (span <= 1) return o.lr;
  const double t = std::min(1.0, static_cast<double>(step - o.warmup_steps) / (span - 1));
  return floor + (o.lr - floor) * 0.5 * (1.0 + std::cos(M_PI * t));
}

Trainer::Trainer(const TrainerOptions& options, std::shared_ptr<const PairSource> train,
                 std::shared_ptr<const PairSource> validation, ValidationExtension extension)
    : options_(options),
      device_(torch::kCPU),
      train_(std::move(train)),
      validation_(std::move(validation)),
      extension_(std::move(extension)) {
  options_.Check();
  device_ = torch::Device(options_.device);
  RCM_CHECK(train_ != nullptr, "no training pair source");
  RCM_CHECK(train_->size() > 0, "the training pair source is empty: ", train_->Describe());
  RCM_CHECK(validation_ == nullptr || validation_->size() > 0,
            "the validation pair source is empty: ", validation_->Describe());
  RCM_CHECK((!extension_.evaluate && !extension_.evaluate_model) ||
                !extension_.metric_names.empty(),
            "a validation extension must name its metrics");
  for (const auto& name : extension_.plotted) {
    RCM_CHECK(std::find(extension_.metric_names.begin(), extension_.metric_names.end(), name) !=
                  extension_.metric_names.end(),
              "plotted metric '", name, "' is not one of the extension's metrics");
  }

  // 1. The output folder: checks only, nothing is changed yet.
  const fs::path out(options_.output_dir);
  const fs::path run_json = out / "run.json";
  checkpoints_ = std::make_unique<CheckpointDir>((out / "checkpoints").string(),
                                                 options_.keep_checkpoints);
  const bool exists_nonempty = fs::exists(out) && !fs::is_empty(out);
  RCM_CHECK(!fs::exists(out) || fs::is_directory(out), "output ", out.string(),
            " exists and is not a folder");
  std::optional<std::string> resume_from;
  if (exists_nonempty) {
    const bool is_run = fs::exists(run_json);
    if (options_.resume) {
      RCM_CHECK(is_run, "output folder ", out.string(),
                " is not empty and holds no rcm training run (no run.json); refusing to use it");
      const auto previous = TrainerOptions::FromJson(ReadText(run_json));
      const std::string field = previous.FirstIncompatibleField(options_);
      RCM_CHECK(field.empty(), "cannot resume the run in ", out.string(), ": option '", field,
                "' differs from that run's (see its run.json)");
      resume_from = checkpoints_->Latest();
    } else if (options_.force) {
      RCM_CHECK(is_run, "output folder ", out.string(),
                " is not empty and holds no rcm training run; --force only replaces a run");
    } else {
      RCM_THROW("output folder ", out.string(),
                is_run ? " already holds a training run: pass --resume to continue it or "
                         "--force to start over (deletes its checkpoints and log)"
                       : " exists and is not empty; choose a new folder");
    }
  }

  // 2. The model (seeded init or weights) and the optimizer.
  torch::manual_seed(options_.seed);
  if (!options_.init_weights.empty()) {
    auto file = ReadSafetensors(options_.init_weights);
    std::map<std::string, torch::Tensor> weights = std::move(file.tensors);
    model_ = BuildRcmModel(weights, options_.init_weights);
    RCM_CHECK(model_->config.variant == options_.variant, "init weights ",
              options_.init_weights, " are ", VariantName(model_->config.variant),
              ", the run trains ", VariantName(options_.variant));
  } else {
    model_ = RcmModel(ModelConfig(options_.variant));
    if (options_.he_init) InitializeExtractorForTraining(*model_);
    // As for inference (BuildRcmModel): channels-last convolutions are 2-3×
    // faster on the CPU; the extractor forward of a 320×240 pair takes
    // 0.19 s instead of 0.32 s here, and the decoder's backward gains too.
    model_->extractor->UseChannelsLast();
  }
  base_modules_ = PaperBaseModules();
  if (!options_.init_extractor.empty()) {
    const ExtractorBase base = ReadExtractorBase(options_.init_extractor);
    LoadExtractorBase(base, *model_);
    base_modules_ = base.modules;
  }
  model_->to(device_);
  // Two parameter groups: the rest at the schedule's rate, then the base
  // parts at base_lr_ratio of it (when they train at all). trained_ lists
  // them in the optimizer's order.
  NamedParameters rest, base;
  std::vector<int> prefix_hits(options_.frozen_prefixes.size(), 0);
  for (auto& kv : model_->named_parameters()) {
    const bool in_base = IsInModules(kv.key(), base_modules_);
    bool frozen_by_prefix = false;
    for (size_t i = 0; i < options_.frozen_prefixes.size(); ++i) {
      if (HasPrefix(kv.key(), options_.frozen_prefixes[i])) {
        frozen_by_prefix = true;
        ++prefix_hits[i];
      }
    }
    if ((options_.freeze_extractor && in_base) || frozen_by_prefix) {
      kv.value().requires_grad_(false);
    } else {
      kv.value().requires_grad_(true);
      (in_base ? base : rest).emplace_back(kv.key(), kv.value());
    }
  }
  for (size_t i = 0; i < prefix_hits.size(); ++i) {
    RCM_CHECK(prefix_hits[i] > 0, "frozen prefix '", options_.frozen_prefixes[i],
              "' names no parameter of the ", VariantName(model_->config.variant),
              " model (parameter names start with e.g. extractor, gnn, gnn_fine, kenc, assign)");
  }
  RCM_CHECK(!rest.empty() || !base.empty(), "nothing left to train: every parameter is frozen");
  const auto adamw = torch::optim::AdamWOptions(options_.lr)
                         .betas({options_.beta1, options_.beta2})
                         .eps(options_.adam_eps)
                         .weight_decay(options_.weight_decay);
  std::vector<torch::optim::OptimizerParamGroup> groups;
  for (const NamedParameters* part : {&rest, &base}) {
    if (part->empty()) continue;
    std::vector<torch::Tensor> params;
    for (const auto& np : *part) {
      params.push_back(np.second);
      trained_.push_back(np);
    }
    groups.emplace_back(params, std::make_unique<torch::optim::AdamWOptions>(adamw));
  }
  base_group_ = base.empty() ? -1 : static_cast<int>(groups.size()) - 1;
  optimizer_ = std::make_unique<torch::optim::AdamW>(std::move(groups), adamw);

  // 3. Resume.
  if (resume_from) {
    const CheckpointInfo info = LoadCheckpoint(*resume_from, *model_, trained_, *optimizer_);
    const auto it = info.metadata.find("options");
    if (it != info.metadata.end()) {
      const std::string field = TrainerOptions::FromJson(it->second).FirstIncompatibleField(options_);
      RCM_CHECK(field.empty(), "checkpoint ", *resume_from, " was written with another '", field,
                "'");
    }
    step_ = info.step;
    elapsed_before_ = info.elapsed_seconds;
  }

  // 4. Now the folder may change.
  if (exists_nonempty && options_.force && !options_.resume) {
    fs::remove_all(out / "checkpoints");
    for (const char* f : {"log.csv", "loss_curve.svg", "run.json"}) fs::remove(out / f);
  }
  fs::create_directories(out / "checkpoints");
  WriteTextFileAtomically(run_json, options_.ToJson() + "\n");
  SetTrainMode();
}

Trainer::~Trainer() = default;

void Trainer::SetTrainMode() {
  model_->train();
  if (options_.freeze_norm_statistics) {
    for (const auto& m : model_->modules(/*include_self=*/false)) {
      if (m->as<torch::nn::BatchNorm2dImpl>() != nullptr) m->eval();
    }
  }
  if (options_.freeze_extractor) {
    // Frozen parts in eval mode (BatchNorm statistics, were there any, stay put).
    for (auto& kv : model_->extractor->named_children()) {
      for (const auto& m : base_modules_) {
        if (kv.key() == m) kv.value()->eval();
      }
    }
  }
}

StepStats Trainer::Step(const Batch& batch_in) {
  const auto t0 = Clock::now();
  SetTrainMode();
  const Batch batch = device_.is_cpu() ? batch_in : batch_in.To(device_);
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(
      MixSeed(options_.seed, static_cast<uint64_t>(step_), kSeedStreamStep));

  TrainingForwardOptions fwd;
  fwd.inference.max_keypoints = options_.max_keypoints;
  fwd.inference.match_threshold = options_.match_threshold;
  fwd.inference.attention_block_elements = options_.attention_block_elements;
  fwd.pad_keypoints_to = options_.pad_keypoints_to;
  if (options_.loss.detector_weight > 0) fwd.detector_labels = options_.detector_labels;
  StepStats s;
  auto t = Clock::now();
  auto lap = [&t](double& field) {
    const auto now = Clock::now();
    field = Seconds(t, now);
    t = now;
  };
  // The forward passes and losses under the chosen precision; the backward
  // follows the recorded graph's dtypes (as Python's autocast advises).
  std::optional<BFloat16Autocast> autocast;
  autocast.emplace(options_.precision == Precision::kBFloat16, device_);
  const auto passes = ForwardCoarse(*model_, batch.images0, batch.images1, fwd, gen, {},
                                    batch.valid0, batch.valid1);
  lap(s.forward_seconds);
  BatchLossOptions lo;
  lo.supervision = SupervisionOptions::For(model_->config);
  lo.loss = options_.loss;
  lo.fine_sampling = options_.fine_sampling;
  const BatchLosses result = ComputeBatchLosses(*model_, passes, batch.geometry, lo, gen);
  autocast.reset();

  s.lr = LearningRateAt(options_, step_);
  s.pairs = batch.size();
  const LossTerms& l = result.losses;
  s.loss = l.loss.item<double>();
  s.loss_c = l.loss_c.item<double>();
  s.loss_c_pos = l.loss_c_pos.item<double>();
  s.loss_c_neg = l.loss_c_neg.item<double>();
  s.loss_f = l.loss_f.item<double>();
  s.loss_s = l.loss_s.item<double>();
  if (l.loss_d.defined()) s.loss_d = l.loss_d.item<double>();
  for (const auto& p : result.pairs) s.gt_matches += p.targets.coarse.i_ids.size(0);
  lap(s.loss_seconds);

  optimizer_->zero_grad();
  if (std::isfinite(s.loss)) {
    l.loss.backward();
    std::vector<torch::Tensor> params;
    for (const auto& np : trained_) params.push_back(np.second);
    s.grad_norm = torch::nn::utils::clip_grad_norm_(
        params, options_.grad_clip_norm > 0 ? options_.grad_clip_norm
                                            : std::numeric_limits<double>::infinity());
  } else {
    s.grad_norm = std::numeric_limits<double>::quiet_NaN();
  }
  s.skipped = !std::isfinite(s.loss) || !std::isfinite(s.grad_norm);
  lap(s.backward_seconds);
  if (!s.skipped) {
    auto& groups = optimizer_->param_groups();
    for (size_t g = 0; g < groups.size(); ++g) {
      const bool base = static_cast<int>(g) == base_group_;
      static_cast<torch::optim::AdamWOptions&>(groups[g].options())
          .lr(base ? s.lr * options_.base_lr_ratio : s.lr);
    }
    optimizer_->step();
  }
  optimizer_->zero_grad();
  lap(s.update_seconds);
  ++step_;
  s.step = step_;
  s.seconds = Seconds(t0, Clock::now());
  return s;
}

ValidationMetrics Trainer::Validate() {
  RCM_CHECK(validation_ != nullptr, "no validation pair source");
  torch::NoGradGuard no_grad;
  const int64_t n = std::min<int64_t>(options_.validation_pairs, validation_->size());
  while (static_cast<int64_t>(validation_cache_.size()) < n) {
    const int64_t i = static_cast<int64_t>(validation_cache_.size());
    at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(
        MixSeed(options_.seed, static_cast<uint64_t>(i), kSeedStreamValidation));
    validation_cache_.push_back(validation_->Get(i, gen));
  }
  model_->eval();
  TrainingForwardOptions fwd;
  fwd.inference.max_keypoints = options_.max_keypoints;
  fwd.inference.match_threshold = options_.match_threshold;
  fwd.inference.attention_block_elements = options_.attention_block_elements;
  if (options_.loss.detector_weight > 0) fwd.detector_labels = options_.detector_labels;
  BatchLossOptions lo;
  lo.supervision = SupervisionOptions::For(model_->config);
  lo.loss = options_.loss;
  ValidationMetrics m;
  std::vector<ValidationPair> pairs;
  int64_t matches = 0, correct = 0, counted = 0, switch_right = 0;
  for (int64_t i = 0; i < n; ++i) {
    const TrainingPair& tp = validation_cache_[i];
    Batch batch = CollatePairs({tp}, model_->config.size_multiple());
    if (!device_.is_cpu()) batch = batch.To(device_);
    at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(
        MixSeed(options_.seed ^ 0x5A5A5A5Aull, static_cast<uint64_t>(i), kSeedStreamValidation));
    const auto passes = ForwardCoarse(*model_, batch.images0, batch.images1, fwd, gen, {},
                                      batch.valid0, batch.valid1);
    const BatchLosses res = ComputeBatchLosses(*model_, passes, batch.geometry, lo, gen);
    const CoarsePass& pass = passes[0];
    const PairSupervision& sup = res.pairs[0];
    m.loss += res.losses.loss.item<double>();
    m.loss_c += res.losses.loss_c.item<double>();
    m.loss_f += res.losses.loss_f.item<double>();
    m.loss_s += res.losses.loss_s.item<double>();
    if (res.losses.loss_d.defined()) m.loss_d += res.losses.loss_d.item<double>();

    const CheckedMatches cm = CheckMatches(model_->config, pass, sup.expec_f, batch.geometry[0],
                                           options_.validation_precision_px);
    const auto& src = cm.source;
    const auto& tgt = cm.target;
    ValidationPair vp;
    vp.name = tp.name;
    vp.geometry = tp.geometry;
    vp.size0 = batch.valid0[0];
    vp.size1 = batch.valid1[0];
    vp.points0 = (pass.switched ? tgt : src).cpu();
    vp.points1 = (pass.switched ? src : tgt).cpu();
    vp.correct = cm.correct.cpu();
    vp.switched = pass.switched;
    if (sup.targets.switch_.valid) vp.switch_gt = sup.targets.switch_.switch_;
    matches += src.size(0);
    correct += cm.correct.sum().item<int64_t>();
    counted += cm.counted.sum().item<int64_t>();
    if (vp.switch_gt) {
      ++m.switch_pairs;
      switch_right += (*vp.switch_gt == vp.switched) ? 1 : 0;
    }
    pairs.push_back(std::move(vp));
  }
  m.pairs = n;
  m.mean_matches = static_cast<double>(matches) / n;
  m.precision = counted > 0 ? static_cast<double>(correct) / counted : 0.0;
  m.switch_accuracy = m.switch_pairs > 0 ? static_cast<double>(switch_right) / m.switch_pairs : 0;
  m.loss /= n;
  m.loss_c /= n;
  m.loss_f /= n;
  m.loss_s /= n;
  m.loss_d /= n;
  if (extension_.evaluate) m.extra = extension_.evaluate(pairs);
  if (extension_.evaluate_model) {
    for (const auto& kv : extension_.evaluate_model(model_, step_)) m.extra[kv.first] = kv.second;
  }
  SetTrainMode();
  return m;
}

std::string Trainer::SaveCheckpointNow() {
  CheckpointInfo info;
  info.step = step_;
  info.elapsed_seconds = elapsed_before_ + elapsed_;
  info.metadata["options"] = options_.ToJson();
  info.metadata["variant"] = VariantName(options_.variant);
  const std::string path = checkpoints_->PathFor(step_);
  SaveCheckpoint(path, *model_, trained_, *optimizer_, info);
  checkpoints_->Commit(step_);
  return path;
}

void Trainer::ExportModel(const std::string& path) const {
  ExportWeights(path, *model_,
                {{"variant", VariantName(options_.variant)},
                 {"step", std::to_string(step_)},
                 {"trained_by", "rcm train"},
                 {"freeze_extractor", options_.freeze_extractor ? "true" : "false"},
                 {"init_extractor", options_.init_extractor},
                 {"train_data", train_->Describe()}});
}

LossCurveOptions Trainer::CurveOptions() const {
  LossCurveOptions o;
  for (const auto& name : extension_.plotted) o.metric_columns.push_back("val_" + name);
  o.reference_lines = extension_.reference_lines;
  return o;
}

std::vector<std::string> Trainer::CsvColumns() const {
  std::vector<std::string> c = {"step",   "time",       "lr",       "loss",       "loss_c",
                                "loss_c_pos", "loss_c_neg", "loss_f", "loss_s", "grad_norm",
                                "pairs_per_s", "gt_matches"};
  const bool detector = options_.loss.detector_weight > 0;
  if (detector) c.push_back("loss_d");
  if (validation_ != nullptr) {
    for (const char* v : {"val_matches", "val_precision", "val_switch_acc", "val_loss",
                          "val_loss_c", "val_loss_f", "val_loss_s"}) {
      c.push_back(v);
    }
    if (detector) c.push_back("val_loss_d");
    for (const auto& name : extension_.metric_names) c.push_back("val_" + name);
  }
  return c;
}

TrainResult Trainer::Run(std::optional<int64_t> stop_at) {
  const int64_t end = stop_at ? std::min(*stop_at, options_.steps) : options_.steps;
  TrainResult result;
  result.first_step = step_;
  const fs::path out(options_.output_dir);
  const std::string csv = (out / "log.csv").string(), svg = (out / "loss_curve.svg").string();
  CsvLog log(csv, CsvColumns(), step_);
  DataLoaderOptions dl;
  dl.batch_size = options_.batch_size;
  dl.workers = options_.workers;
  dl.prefetch = options_.prefetch;
  dl.seed = options_.seed;
  dl.size_multiple = model_->config.size_multiple();
  std::unique_ptr<DataLoader> loader;
  if (step_ < end) loader = std::make_unique<DataLoader>(train_, dl, step_);
  std::unique_ptr<ProgressBar> bar;
  if (options_.progress) {
    bar = std::make_unique<ProgressBar>(options_.steps, options_.progress_every);
    if (step_ > 0) bar->Message("resuming at step " + std::to_string(step_));
  }
  const auto start = Clock::now();
  int64_t pairs_done = 0;
  int64_t last_checkpoint_step = -1;
  auto record_validation = [&](std::map<std::string, double>& row) {
    const ValidationMetrics v = Validate();
    row["val_matches"] = v.mean_matches;
    row["val_precision"] = v.precision;
    row["val_switch_acc"] = v.switch_accuracy;
    row["val_loss"] = v.loss;
    row["val_loss_c"] = v.loss_c;
    row["val_loss_f"] = v.loss_f;
    row["val_loss_s"] = v.loss_s;
    if (options_.loss.detector_weight > 0) row["val_loss_d"] = v.loss_d;
    for (const auto& name : extension_.metric_names) {
      const auto it = v.extra.find(name);
      if (it != v.extra.end()) row["val_" + name] = it->second;
    }
    if (bar) {
      char buf[256];
      std::snprintf(buf, sizeof(buf),
                    "validation at step %lld: %.1f matches/pair, precision %.3f, switcher %.3f "
                    "(%lld pairs), loss %.4g",
                    static_cast<long long>(step_), v.mean_matches, v.precision,
                    v.switch_accuracy, static_cast<long long>(v.switch_pairs), v.loss);
      std::string line = buf;
      for (const auto& kv : v.extra) line += ", " + kv.first + " " + std::to_string(kv.second);
      bar->Message(line);
    }
    result.last_validation = v;
  };

  while (step_ < end) {
    if (options_.max_seconds > 0 && Seconds(start, Clock::now()) >= options_.max_seconds) {
      result.stopped_by_time = true;
      if (bar) bar->Message("time budget reached at step " + std::to_string(step_));
      break;
    }
    const Batch batch = loader->Next();
    RCM_CHECK(batch.step == step_, "data loader out of step");
    const StepStats s = Step(batch);
    pairs_done += s.pairs;
    elapsed_ = Seconds(start, Clock::now());
    const double rate = pairs_done / std::max(elapsed_, 1e-9);
    std::map<std::string, double> row = {
        {"step", static_cast<double>(s.step)}, {"time", elapsed_before_ + elapsed_},
        {"lr", s.lr}, {"loss", s.loss}, {"loss_c", s.loss_c}, {"loss_c_pos", s.loss_c_pos},
        {"loss_c_neg", s.loss_c_neg}, {"loss_f", s.loss_f}, {"loss_s", s.loss_s},
        {"grad_norm", s.grad_norm}, {"pairs_per_s", rate},
        {"gt_matches", static_cast<double>(s.gt_matches)}};
    if (options_.loss.detector_weight > 0) row["loss_d"] = s.loss_d;
    if (s.skipped && bar) {
      bar->Message("step " + std::to_string(s.step) + ": non-finite loss or gradient, skipped");
    }
    if (validation_ != nullptr &&
        ((options_.validate_every > 0 && step_ % options_.validate_every == 0) ||
         step_ == options_.steps)) {
      record_validation(row);
    }
    log.Append(row);
    result.steps.push_back(s);
    if (bar) {
      const double eta = (options_.steps - step_) * options_.batch_size / std::max(rate, 1e-9);
      std::vector<std::pair<std::string, double>> terms = {
          {"loss", s.loss}, {"c", s.loss_c}, {"f", s.loss_f}, {"s", s.loss_s}};
      if (options_.loss.detector_weight > 0) terms.emplace_back("d", s.loss_d);
      terms.emplace_back("lr", s.lr);
      bar->Update(step_, rate, eta, terms);
    }
    if (options_.checkpoint_every > 0 && step_ % options_.checkpoint_every == 0) {
      result.last_checkpoint = SaveCheckpointNow();
      last_checkpoint_step = step_;
      WriteLossCurveSvg(csv, svg, CurveOptions());
    }
  }
  elapsed_ = Seconds(start, Clock::now());
  if (last_checkpoint_step != step_) result.last_checkpoint = SaveCheckpointNow();
  if (!result.steps.empty() || fs::exists(csv)) WriteLossCurveSvg(csv, svg, CurveOptions());
  if (bar) bar->Finish();
  result.last_step = step_;
  return result;
}

}  // namespace rcm
