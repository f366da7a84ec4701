#include "rcm/train/descriptor_trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>

#include <nlohmann/json.hpp>

#include "rcm/io/safetensors.h"
#include "rcm/model/extractor_base.h"
#include "rcm/train/matcher_init.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// The frozen part of ExtractorImpl::Forward that the cache needs: the
// encoder's output x3 and the detector's NMS scores (spec §1), without the
// decoder, which costs as much again. A test checks it against Forward.
ImageFeatures EncodeAndDetect(ExtractorImpl& e, const torch::Tensor& images, int nms_radius) {
  namespace F = torch::nn::functional;
  auto block = [](torch::nn::Conv2d& a, torch::nn::Conv2d& b, const torch::Tensor& x) {
    return torch::relu(b(torch::relu(a(x))));
  };
  auto pool = [](const torch::Tensor& x) { return F::max_pool2d(x, F::MaxPool2dFuncOptions(2)); };
  const auto x1 = e.EncodeHighResolution(images.contiguous(torch::MemoryFormat::ChannelsLast), 0);
  const auto x2 = block(e.conv3a, e.conv3b, pool(x1));
  ImageFeatures f;
  f.x3 = block(e.conv4a, e.conv4b, pool(x2));
  f.logits = e.convPb(torch::relu(e.convPa(f.x3)));
  auto s = torch::softmax(f.logits, 1).narrow(1, 0, 64);
  const int64_t b = s.size(0), h = s.size(2), w = s.size(3);
  s = s.permute({0, 2, 3, 1}).reshape({b, h, w, 8, 8}).permute({0, 1, 3, 2, 4}).reshape(
      {b, h * 8, w * 8});
  f.scores = SimpleNms(s, nms_radius);
  return f;
}

std::string TemperatureName(double t) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%g", t);
  return buf;
}

}  // namespace

void DescriptorStageOptions::Check() const {
  trainer.Check();
  RCM_CHECK(gt_weight >= 0 && distill_weight >= 0 && switch_weight >= 0,
            "loss weights must be >= 0");
  RCM_CHECK(gt_weight > 0 || distill_weight > 0,
            "the descriptor stage needs a GT or a distillation loss (both weights are 0)");
  RCM_CHECK(temperature > 0, "temperature must be > 0, got ", temperature);
  RCM_CHECK(initial_descriptor_gain > 0, "initial_descriptor_gain must be > 0, got ",
            initial_descriptor_gain);
  RCM_CHECK(teacher_dim >= 1 && teacher_dim <= 256, "teacher_dim must be in [1, 256], got ",
            teacher_dim);
  RCM_CHECK(!assignment_temperatures.empty(), "at least one assignment temperature is needed");
  for (double t : assignment_temperatures) {
    RCM_CHECK(t > 0, "assignment temperatures must be > 0, got ", t);
  }
  RCM_CHECK(match_threshold >= 0 && match_threshold < 1, "match_threshold must be in [0, 1)");
}

// One pair's targets in the GT direction (source = the larger-scale image).
struct DescriptorTrainer::StageTargets {
  bool switched = false;           // image 1 is the source
  torch::Tensor keypoints;         // [N, 2] source keypoints
  torch::Tensor grid;              // [M, 2] target grid points
  torch::Tensor labels;            // [N] GT cell or −1
  torch::Tensor i_ids, j_ids;      // GT matches
  torch::Tensor cell_mask;         // [M] bool: the cell lies in the valid target region
  torch::Tensor teacher0, teacher1;  // [D, N], [D, M] (distillation only)
  SwitchTargets switch_;           // the switch label (caller's order)
};

// A training pair with its frozen parts computed once (cached_pairs mode).
struct DescriptorTrainer::CachedPair {
  torch::Tensor x3_0, x3_1;  // [1, 128, H/8, W/8] encoder outputs, caller's order
  StageTargets targets;
};

DescriptorTrainer::DescriptorTrainer(const DescriptorStageOptions& options,
                                     std::shared_ptr<const PairSource> train,
                                     std::shared_ptr<const PairSource> validation,
                                     DescriptorTeacher teacher)
    : options_(options),
      device_(torch::kCPU),
      train_(std::move(train)),
      validation_(std::move(validation)),
      teacher_(std::move(teacher)) {
  options_.Check();
  const TrainerOptions& t = options_.trainer;
  device_ = torch::Device(t.device);
  RCM_CHECK(train_ != nullptr && train_->size() > 0, "the training pair source is empty");
  RCM_CHECK(validation_ == nullptr || validation_->size() > 0,
            "the validation pair source is empty");
  RCM_CHECK(options_.distill_weight == 0 || teacher_ != nullptr,
            "distillation (weight ", options_.distill_weight, ") needs a teacher");
  const fs::path out(t.output_dir);
  RCM_CHECK(!fs::exists(out) || fs::is_directory(out), "output ", out.string(),
            " exists and is not a folder");
  if (fs::exists(out) && !fs::is_empty(out)) {
    RCM_CHECK(t.force, "output folder ", out.string(),
              " is not empty; choose a new folder or pass --force to replace its files");
  }

  torch::manual_seed(t.seed);
  if (!t.init_weights.empty()) {
    model_ = BuildRcmModel(ReadSafetensors(t.init_weights).tensors, t.init_weights);
    RCM_CHECK(model_->config.variant == t.variant, "init weights ", t.init_weights, " are ",
              VariantName(model_->config.variant), ", the stage trains ", VariantName(t.variant));
  } else {
    model_ = RcmModel(ModelConfig(t.variant));
    if (t.he_init) InitializeExtractorForTraining(*model_);
    model_->extractor->UseChannelsLast();
  }
  if (!t.init_extractor.empty()) {
    LoadExtractorBase(ReadExtractorBase(t.init_extractor), *model_);
  }
  if (t.init_weights.empty() && options_.initial_descriptor_gain != 1.0) {
    torch::NoGradGuard no_grad;
    model_->extractor->merge_c->weight.mul_(options_.initial_descriptor_gain);
    model_->extractor->merge_c->bias.mul_(options_.initial_descriptor_gain);
  }
  model_->to(device_);
  if (options_.distill_weight > 0) {
    distill_map_ = torch::nn::Conv1d(torch::nn::Conv1dOptions(256, options_.teacher_dim, 1));
    distill_map_->to(device_);
  }

  // The encoder and detector stay frozen (the pretrained base), and so does
  // cpe_f (fine features only); the rest of the extractor trains, except the
  // decoder above 1/8 unless train_decoder.
  frozen_modules_ = kBaseEncoderDetectorModules;
  frozen_modules_.push_back("cpe_f");
  if (options_.cached_pairs > 0) {
    // d1 and d2 are not computed while training on the cache: lin2 and lin1
    // start at zero and stay there (their biases are constants merge_c
    // absorbs), so the descriptors are the same with or without them.
    torch::NoGradGuard no_grad;
    model_->extractor->lin1->weight.zero_();
    model_->extractor->lin2->weight.zero_();
    frozen_modules_.push_back("lin1");
    frozen_modules_.push_back("lin2");
  }
  if (!options_.train_decoder || options_.cached_pairs > 0) {
    for (const char* m : {"conv6a", "conv6b", "conv7a", "conv7b", "conv8a", "conv8b", "up1",
                          "up2", "up3"}) {
      frozen_modules_.push_back(m);
    }
  }
  for (auto& kv : model_->named_parameters()) kv.value().requires_grad_(false);
  for (auto& child : model_->extractor->named_children()) {
    if (std::find(frozen_modules_.begin(), frozen_modules_.end(), child.key()) !=
        frozen_modules_.end()) {
      continue;
    }
    for (auto& p : child.value()->named_parameters()) {
      p.value().requires_grad_(true);
      trained_.emplace_back("extractor." + child.key() + "." + p.key(), p.value());
    }
  }
  if (distill_map_) {
    for (auto& p : distill_map_->named_parameters()) {
      trained_.emplace_back("distill_map." + p.key(), p.value());
    }
  }
  std::vector<torch::Tensor> params;
  for (const auto& np : trained_) params.push_back(np.second);
  optimizer_ = std::make_unique<torch::optim::AdamW>(
      params, torch::optim::AdamWOptions(t.lr)
                  .betas({t.beta1, t.beta2})
                  .eps(t.adam_eps)
                  .weight_decay(t.weight_decay));
  fs::create_directories(out);
}

DescriptorTrainer::~DescriptorTrainer() = default;

void DescriptorTrainer::SetTrainMode() {
  model_->train();
  for (auto& child : model_->extractor->named_children()) {
    if (std::find(frozen_modules_.begin(), frozen_modules_.end(), child.key()) !=
        frozen_modules_.end()) {
      child.value()->eval();
    }
  }
  // Nothing after the descriptors runs here; keep it in eval mode anyway.
  model_->kenc->eval();
  model_->gnn->eval();
  model_->gnn_fine->eval();
}

DescriptorTrainer::StageTargets DescriptorTrainer::Supervise(
    const ImageFeatures& f0, const ImageFeatures& f1, const torch::Tensor& teacher0,
    const torch::Tensor& teacher1, const PairGeometry& geometry, ImageSize valid0,
    ImageSize valid1, bool pad, at::Generator generator) {
  torch::NoGradGuard no_grad;
  const TrainerOptions& t = options_.trainer;
  InferenceOptions inference;
  inference.max_keypoints = t.max_keypoints;
  const SupervisionOptions sup = SupervisionOptions::For(model_->config);
  const int64_t c = model_->config.coarse_stride();
  const ImageSize full{f0.scores.size(1), f0.scores.size(2)};

  auto keypoints = [&](const ImageFeatures& f, ImageSize valid) {
    Keypoints kp = SelectKeypoints(f.scores.select(0, 0), valid.height, valid.width, inference);
    torch::Tensor xy = kp.xy;
    if (pad && t.pad_keypoints_to > 0) {
      xy = PadPoints(xy, t.pad_keypoints_to, valid, inference.remove_borders, generator);
    }
    return xy;
  };
  StageTargets d;
  d.keypoints = keypoints(f0, valid0);
  rcm::PairTargets targets = SupervisePair(geometry, false, d.keypoints, full, sup, generator);
  d.switch_ = targets.switch_;
  d.switched = d.switch_.valid && d.switch_.switch_;
  if (d.switched) {
    d.keypoints = keypoints(f1, valid1);
    targets = SupervisePair(geometry, true, d.keypoints, full, sup, generator);
  }
  const ImageSize valid_t = d.switched ? valid0 : valid1;
  d.labels = targets.coarse.labels;
  d.i_ids = targets.coarse.i_ids;
  d.j_ids = targets.coarse.j_ids;
  d.grid = targets.grid.Points(d.keypoints.options());
  d.cell_mask = (d.grid.select(1, 0) < valid_t.width) & (d.grid.select(1, 1) < valid_t.height);
  if (teacher0.defined()) {
    d.teacher0 = TeacherDescriptorsAt(d.switched ? teacher1 : teacher0, d.keypoints, c);
    d.teacher1 = TeacherDescriptorsAt(d.switched ? teacher0 : teacher1, d.grid, c);
  }
  return d;
}

void DescriptorTrainer::BuildCache() {
  const TrainerOptions& t = options_.trainer;
  const int64_t n = options_.cached_pairs;
  DataLoaderOptions dl;
  dl.batch_size = 1;
  dl.workers = t.workers;
  dl.prefetch = t.prefetch;
  dl.seed = t.seed;
  dl.size_multiple = model_->config.size_multiple();
  DataLoader loader(train_, dl, 0);
  model_->eval();
  torch::NoGradGuard no_grad;
  const auto start = Clock::now();
  std::unique_ptr<ProgressBar> bar;
  if (t.progress) bar = std::make_unique<ProgressBar>(n, t.progress_every);
  for (int64_t i = 0; i < n; ++i) {
    Batch batch = loader.Next();
    if (!device_.is_cpu()) batch = batch.To(device_);
    at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(
        MixSeed(t.seed, static_cast<uint64_t>(i), kSeedStreamSample));
    const auto images = torch::cat({batch.images0, batch.images1}, 0);
    const auto f = EncodeAndDetect(*model_->extractor, images, InferenceOptions().nms_radius);
    if (i == 0) {
      // EncodeAndDetect repeats part of Forward: check that they agree.
      const auto full = model_->extractor->Forward(images, InferenceOptions().nms_radius);
      RCM_CHECK(torch::allclose(full.x3, f.x3, 1e-4, 1e-5) && torch::equal(full.scores > 0, f.scores > 0),
                "descriptor stage: the cached encoder disagrees with ExtractorImpl::Forward");
    }
    torch::Tensor teacher;
    if (options_.distill_weight > 0) teacher = teacher_(images);
    const auto per = f.Split();
    CachedPair p;
    p.x3_0 = per[0].x3.contiguous();
    p.x3_1 = per[1].x3.contiguous();
    const auto t0 = teacher.defined() ? teacher.narrow(0, 0, 1) : torch::Tensor();
    const auto t1 = teacher.defined() ? teacher.narrow(0, 1, 1) : torch::Tensor();
    p.targets = Supervise(per[0], per[1], t0, t1, batch.geometry[0], batch.valid0[0],
                          batch.valid1[0], /*pad=*/true, gen);
    cache_.push_back(std::move(p));
    if (bar) {
      const double rate = (i + 1) / std::max(Seconds(start, Clock::now()), 1e-9);
      bar->Update(i + 1, rate, (n - i - 1) / rate, {});
    }
  }
  if (bar) {
    bar->Finish();
    bar->Message("cached " + std::to_string(n) + " pairs in " +
                 FormatDuration(Seconds(start, Clock::now())));
  }
  SetTrainMode();
}

DescriptorStepStats DescriptorTrainer::Step(const Batch& batch_in) {
  const auto t0 = Clock::now();
  SetTrainMode();
  const TrainerOptions& t = options_.trainer;
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(
      MixSeed(t.seed, static_cast<uint64_t>(step_), kSeedStreamStep));
  // Per pair: its targets, and the features of image 0 and image 1 (rows k
  // and b + k of `f`).
  std::vector<StageTargets> targets;
  ImageFeatures f;
  int64_t b = 0;
  if (!cache_.empty()) {
    b = t.batch_size;
    const auto pick = torch::randint(static_cast<int64_t>(cache_.size()), {b}, gen, torch::kLong);
    std::vector<torch::Tensor> x3(2 * b);
    for (int64_t k = 0; k < b; ++k) {
      const CachedPair& p = cache_[pick[k].item<int64_t>()];
      x3[k] = p.x3_0;
      x3[b + k] = p.x3_1;
      targets.push_back(p.targets);
    }
    // Only the parts at 1/8 and coarser run; d1 and d2, which lin2 and lin1
    // (at zero, frozen) would read, are zero maps of their shapes.
    f.x3 = torch::cat(x3, 0);
    f.cDa = model_->extractor->DescriptorHead(f.x3);
    if (model_->config.lite()) f.d4 = model_->extractor->LiteCoarseLevel(f.cDa);
    const int64_t h8 = f.x3.size(2), w8 = f.x3.size(3);
    f.d1 = torch::zeros({2 * b, 64, 4 * h8, 4 * w8}, f.x3.options());
    f.d2 = torch::zeros({2 * b, 128, 2 * h8, 2 * w8}, f.x3.options());
    f.scores = torch::zeros({2 * b, 1, 1}, f.x3.options());
  } else {
    const Batch batch = device_.is_cpu() ? batch_in : batch_in.To(device_);
    b = batch.size();
    const auto images = torch::cat({batch.images0, batch.images1}, 0);
    if (options_.train_decoder) {
      f = model_->extractor->Forward(images, InferenceOptions().nms_radius);
    } else {
      // The maps above 1/8 resolution without a graph; the descriptor head
      // (and Lite's 1/16 level) again with one, from the encoder's output.
      {
        torch::NoGradGuard no_grad;
        f = model_->extractor->Forward(images, InferenceOptions().nms_radius);
      }
      f.cDa = model_->extractor->DescriptorHead(f.x3);
      if (model_->config.lite()) f.d4 = model_->extractor->LiteCoarseLevel(f.cDa);
    }
    torch::Tensor teacher;  // image 0 of pair k at row k, image 1 at b + k
    if (options_.distill_weight > 0) teacher = teacher_(images);
    const auto per = f.Split();
    for (int64_t k = 0; k < b; ++k) {
      const auto t0 = teacher.defined() ? teacher.narrow(0, k, 1) : torch::Tensor();
      const auto t1 = teacher.defined() ? teacher.narrow(0, b + k, 1) : torch::Tensor();
      targets.push_back(Supervise(per[k], per[b + k], t0, t1, batch.geometry[k], batch.valid0[k],
                                  batch.valid1[k], /*pad=*/true, gen));
    }
  }
  const auto per = f.Split();
  const auto opts = f.cDa.options();
  std::vector<torch::Tensor> nll, distill, spv;
  auto valid = torch::zeros({b}, torch::TensorOptions(torch::kBool));
  DescriptorStepStats s;
  for (int64_t k = 0; k < b; ++k) {
    const StageTargets& d = targets[k];
    const ImageFeatures& src = per[d.switched ? b + k : k];
    const ImageFeatures& tgt = per[d.switched ? k : b + k];
    const auto desc0 = model_->extractor->SparseDescriptors(src, d.keypoints)[0];
    const auto desc1 = model_->extractor->DenseDescriptors(tgt)[0];
    s.gt_matches += d.i_ids.size(0);
    if (options_.gt_weight > 0) {
      nll.push_back(DualSoftmaxNll(DescriptorScores(desc0, desc1, options_.temperature, d.cell_mask),
                                   d.i_ids, d.j_ids));
    }
    if (options_.distill_weight > 0) {
      const auto m0 = distill_map_(desc0.unsqueeze(0))[0];
      const auto m1 = distill_map_(desc1.unsqueeze(0))[0];
      distill.push_back(DistillationErrors(m0, d.teacher0, options_.distill_type));
      distill.push_back(
          DistillationErrors(m1, d.teacher1, options_.distill_type).index({d.cell_mask}));
    }
    spv.push_back(d.switch_.spv_scale.to(opts.device()));
    valid[k] = d.switch_.valid;
  }
  auto loss = torch::zeros({}, opts);
  if (!nll.empty()) {
    const auto all = torch::cat(nll);
    const auto l = all.numel() > 0 ? all.mean() : torch::zeros({}, opts);
    s.loss_gt = l.item<double>();
    loss = loss + options_.gt_weight * l;
  }
  if (!distill.empty()) {
    const auto l = torch::cat(distill).mean();
    s.loss_distill = l.item<double>();
    loss = loss + options_.distill_weight * l;
  }
  if (options_.switch_weight > 0) {
    const auto probs =
        model_->extractor->EstimateScale(f.cDa.narrow(0, 0, b), f.cDa.narrow(0, b, b));
    const auto l = ComputeSwitchLoss(probs, torch::stack(spv), valid.to(opts.device()), LossOptions());
    s.loss_switch = l.item<double>();
    loss = loss + options_.switch_weight * l;
  }
  s.loss = loss.item<double>();
  s.lr = LearningRateAt(t, step_);
  optimizer_->zero_grad();
  if (std::isfinite(s.loss) && loss.requires_grad()) {
    loss.backward();
    std::vector<torch::Tensor> params;
    for (const auto& np : trained_) params.push_back(np.second);
    s.grad_norm = torch::nn::utils::clip_grad_norm_(
        params, t.grad_clip_norm > 0 ? t.grad_clip_norm : std::numeric_limits<double>::infinity());
    if (std::isfinite(s.grad_norm)) {
      for (auto& g : optimizer_->param_groups()) {
        static_cast<torch::optim::AdamWOptions&>(g.options()).lr(s.lr);
      }
      optimizer_->step();
    }
  }
  optimizer_->zero_grad();
  ++step_;
  s.step = step_;
  s.seconds = Seconds(t0, Clock::now());
  return s;
}

DescriptorValidation DescriptorTrainer::Validate() {
  RCM_CHECK(validation_ != nullptr, "no validation pair source");
  torch::NoGradGuard no_grad;
  const TrainerOptions& t = options_.trainer;
  const int64_t n = std::min<int64_t>(t.validation_pairs, validation_->size());
  while (static_cast<int64_t>(validation_cache_.size()) < n) {
    const int64_t i = static_cast<int64_t>(validation_cache_.size());
    at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(
        MixSeed(t.seed, static_cast<uint64_t>(i), kSeedStreamValidation));
    validation_cache_.push_back(validation_->Get(i, gen));
  }
  model_->eval();
  const size_t nt = options_.assignment_temperatures.size();
  DescriptorValidation v;
  v.pairs = n;
  std::vector<DescriptorMatchStats> assign(nt), mapped(nt);
  DescriptorMatchStats mnn;
  int64_t switch_right = 0, switch_pairs = 0;
  for (int64_t i = 0; i < n; ++i) {
    Batch batch = CollatePairs({validation_cache_[i]}, model_->config.size_multiple());
    if (!device_.is_cpu()) batch = batch.To(device_);
    at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(
        MixSeed(t.seed ^ 0x5A5A5A5Aull, static_cast<uint64_t>(i), kSeedStreamValidation));
    const auto f =
        model_->extractor->Forward(torch::cat({batch.images0, batch.images1}, 0),
                                   InferenceOptions().nms_radius);
    const auto per = f.Split();
    const StageTargets d = Supervise(per[0], per[1], {}, {}, batch.geometry[0], batch.valid0[0],
                                    batch.valid1[0], /*pad=*/false, gen);
    const auto desc0 =
        model_->extractor->SparseDescriptors(per[d.switched ? 1 : 0], d.keypoints)[0];
    const auto desc1 = model_->extractor->DenseDescriptors(per[d.switched ? 0 : 1])[0].index(
        {torch::indexing::Slice(), d.cell_mask});
    DescriptorCells gt;
    gt.cells = torch::nonzero(d.cell_mask).flatten();
    gt.labels = d.labels;
    gt.cols = d.grid.size(0) > 0 ? d.grid.select(1, 0).max().item<int64_t>() /
                                       model_->config.coarse_stride() + 1
                                 : 1;
    auto add = [](DescriptorMatchStats& sum, const DescriptorMatchStats& x) {
      sum.matches += x.matches;
      sum.correct += x.correct;
      sum.near += x.near;
    };
    add(mnn, MutualNearestStats(desc0, desc1, gt));
    torch::Tensor m0, m1;
    if (distill_map_) {
      m0 = torch::nn::functional::conv1d(desc0.unsqueeze(0), distill_map_->weight)[0];
      m1 = torch::nn::functional::conv1d(desc1.unsqueeze(0), distill_map_->weight)[0];
    }
    for (size_t k = 0; k < nt; ++k) {
      const double temp = options_.assignment_temperatures[k];
      add(assign[k], AssignmentStats(desc0, desc1, gt, temp, options_.match_threshold));
      if (distill_map_) {
        add(mapped[k], AssignmentStats(m0, m1, gt, temp, options_.match_threshold));
      }
    }
    if (d.switch_.valid) {
      const auto probs = model_->extractor->EstimateScale(f.cDa.narrow(0, 0, 1), f.cDa.narrow(0, 1, 1));
      const bool predicted = probs[0][0].item<double>() > 0.5;
      ++switch_pairs;
      switch_right += predicted == d.switch_.switch_ ? 1 : 0;
    }
  }
  auto precision = [](const DescriptorMatchStats& s) {
    return s.matches > 0 ? static_cast<double>(s.correct) / s.matches : 0.0;
  };
  auto near = [](const DescriptorMatchStats& s) {
    return s.matches > 0 ? static_cast<double>(s.near) / s.matches : 0.0;
  };
  v.mnn_matches = static_cast<double>(mnn.matches) / n;
  v.mnn_precision = precision(mnn);
  v.mnn_near = near(mnn);
  v.switch_accuracy = switch_pairs > 0 ? static_cast<double>(switch_right) / switch_pairs : 0;
  for (size_t k = 0; k < nt; ++k) {
    v.assign_matches.push_back(static_cast<double>(assign[k].matches) / n);
    v.assign_precision.push_back(precision(assign[k]));
    v.assign_near.push_back(near(assign[k]));
    if (distill_map_) {
      v.mapped_matches.push_back(static_cast<double>(mapped[k].matches) / n);
      v.mapped_precision.push_back(precision(mapped[k]));
      v.mapped_near.push_back(near(mapped[k]));
    }
  }
  SetTrainMode();
  return v;
}

std::vector<std::string> DescriptorTrainer::CsvColumns() const {
  std::vector<std::string> c = {"step", "time", "lr", "loss", "loss_gt", "loss_distill",
                                "loss_s", "grad_norm", "pairs_per_s", "gt_matches"};
  if (validation_ != nullptr) {
    for (const char* name :
         {"val_mnn_matches", "val_mnn_precision", "val_mnn_near", "val_switch_acc"}) {
      c.push_back(name);
    }
    for (double temp : options_.assignment_temperatures) {
      c.push_back("val_t" + TemperatureName(temp) + "_matches");
      c.push_back("val_t" + TemperatureName(temp) + "_precision");
      c.push_back("val_t" + TemperatureName(temp) + "_near");
      if (options_.distill_weight > 0) {
        c.push_back("val_mapped_t" + TemperatureName(temp) + "_matches");
        c.push_back("val_mapped_t" + TemperatureName(temp) + "_precision");
        c.push_back("val_mapped_t" + TemperatureName(temp) + "_near");
      }
    }
  }
  return c;
}

DescriptorStageResult DescriptorTrainer::Run() {
  const TrainerOptions& t = options_.trainer;
  const fs::path out(t.output_dir);
  const std::string csv = (out / "log.csv").string(), svg = (out / "loss_curve.svg").string();
  fs::remove(csv);
  CsvLog log(csv, CsvColumns());
  DataLoaderOptions dl;
  dl.batch_size = t.batch_size;
  dl.workers = t.workers;
  dl.prefetch = t.prefetch;
  dl.seed = t.seed;
  dl.size_multiple = model_->config.size_multiple();
  if (options_.cached_pairs > 0 && cache_.empty()) BuildCache();
  std::unique_ptr<DataLoader> loader;
  if (cache_.empty()) loader = std::make_unique<DataLoader>(train_, dl, 0);
  std::unique_ptr<ProgressBar> bar;
  if (t.progress) bar = std::make_unique<ProgressBar>(t.steps, t.progress_every);
  DescriptorStageResult result;
  const auto start = Clock::now();
  int64_t pairs = 0;
  auto validate = [&](std::map<std::string, double>& row) {
    const DescriptorValidation v = Validate();
    row["val_mnn_matches"] = v.mnn_matches;
    row["val_mnn_precision"] = v.mnn_precision;
    row["val_mnn_near"] = v.mnn_near;
    row["val_switch_acc"] = v.switch_accuracy;
    std::string line = "validation at step " + std::to_string(step_) + ": mnn " +
                       std::to_string(v.mnn_matches) + " matches/pair, precision " +
                       std::to_string(v.mnn_precision) + " (within a cell " +
                       std::to_string(v.mnn_near) + "), switcher " +
                       std::to_string(v.switch_accuracy) + "; assignment";
    for (size_t k = 0; k < options_.assignment_temperatures.size(); ++k) {
      const std::string name = TemperatureName(options_.assignment_temperatures[k]);
      row["val_t" + name + "_matches"] = v.assign_matches[k];
      row["val_t" + name + "_precision"] = v.assign_precision[k];
      row["val_t" + name + "_near"] = v.assign_near[k];
      char buf[128];
      std::snprintf(buf, sizeof(buf), " t%s %.1f/%.3f/%.3f", name.c_str(), v.assign_matches[k],
                    v.assign_precision[k], v.assign_near[k]);
      line += buf;
      if (!v.mapped_matches.empty()) {
        row["val_mapped_t" + name + "_matches"] = v.mapped_matches[k];
        row["val_mapped_t" + name + "_precision"] = v.mapped_precision[k];
        row["val_mapped_t" + name + "_near"] = v.mapped_near[k];
        std::snprintf(buf, sizeof(buf), " (mapped %.1f/%.3f/%.3f)", v.mapped_matches[k],
                      v.mapped_precision[k], v.mapped_near[k]);
        line += buf;
      }
    }
    if (bar) bar->Message(line);
    result.validation = v;
  };
  while (step_ < t.steps) {
    if (t.max_seconds > 0 && Seconds(start, Clock::now()) >= t.max_seconds) {
      if (bar) bar->Message("time budget reached at step " + std::to_string(step_));
      break;
    }
    const Batch batch = loader ? loader->Next() : Batch();
    const DescriptorStepStats s = Step(batch);
    pairs += loader ? batch.size() : t.batch_size;
    const double elapsed = Seconds(start, Clock::now());
    std::map<std::string, double> row = {
        {"step", static_cast<double>(s.step)}, {"time", elapsed}, {"lr", s.lr},
        {"loss", s.loss}, {"loss_gt", s.loss_gt}, {"loss_distill", s.loss_distill},
        {"loss_s", s.loss_switch}, {"grad_norm", s.grad_norm},
        {"pairs_per_s", pairs / std::max(elapsed, 1e-9)},
        {"gt_matches", static_cast<double>(s.gt_matches)}};
    if (validation_ != nullptr && t.validate_every > 0 && step_ % t.validate_every == 0 &&
        step_ < t.steps) {
      validate(row);
    }
    log.Append(row);
    if (bar) {
      const double rate = pairs / std::max(elapsed, 1e-9);
      bar->Update(step_, rate, (t.steps - step_) * t.batch_size / std::max(rate, 1e-9),
                  {{"loss", s.loss}, {"gt", s.loss_gt}, {"dist", s.loss_distill},
                   {"s", s.loss_switch}, {"lr", s.lr}});
    }
  }
  loader.reset();
  result.steps = step_;
  result.seconds = Seconds(start, Clock::now());
  if (validation_ != nullptr) {
    std::map<std::string, double> row = {{"step", static_cast<double>(step_)},
                                         {"time", result.seconds}};
    validate(row);
    log.Append(row);
  }
  if (bar) bar->Finish();
  LossCurveOptions curve;
  curve.loss_columns = {"loss", "loss_gt", "loss_distill", "loss_s"};
  curve.metric_columns = {"val_mnn_precision", "val_switch_acc"};
  curve.title = "RCM descriptor stage";
  WriteLossCurveSvg(csv, svg, curve);

  // The matcher's start: the temperature (and proj) with the most correct
  // matches × precision on the validation pairs.
  MatcherInitOptions init;
  init.temperature = options_.temperature;
  result.chosen_temperature = options_.temperature;
  if (validation_ != nullptr) {
    double best = -1;
    auto consider = [&](const std::vector<double>& matches, const std::vector<double>& prec,
                        bool from_map) {
      for (size_t k = 0; k < matches.size(); ++k) {
        const double score = matches[k] * prec[k] * prec[k];
        if (score > best) {
          best = score;
          result.chosen_temperature = options_.assignment_temperatures[k];
          result.proj_from_distillation = from_map;
        }
      }
    };
    consider(result.validation.assign_matches, result.validation.assign_precision, false);
    if (distill_map_ && options_.proj_from_distillation) {
      consider(result.validation.mapped_matches, result.validation.mapped_precision, true);
    }
    init.temperature = result.chosen_temperature;
  }
  if (result.proj_from_distillation) init.proj_weight = distill_map_->weight.detach().cpu();
  InitializeMatcherFromDescriptors(*model_, init);
  result.model_path = (out / "model.safetensors").string();
  WriteSafetensors(result.model_path, StateDict(*model_),
                   {{"variant", VariantName(t.variant)},
                    {"trained_by", "rcm train-descriptors"},
                    {"steps", std::to_string(step_)},
                    {"init_extractor", t.init_extractor},
                    {"train_data", train_->Describe()}});
  if (distill_map_) {
    WriteSafetensors((out / "distill_map.safetensors").string(), StateDict(*distill_map_));
  }
  nlohmann::json j;
  j["steps"] = step_;
  j["seconds"] = result.seconds;
  j["gt_weight"] = options_.gt_weight;
  j["temperature"] = options_.temperature;
  j["distill_weight"] = options_.distill_weight;
  j["distill_type"] = DistillationLossTypeName(options_.distill_type);
  j["switch_weight"] = options_.switch_weight;
  j["initial_descriptor_gain"] = options_.initial_descriptor_gain;
  j["train_decoder"] = options_.train_decoder;
  j["cached_pairs"] = options_.cached_pairs;
  j["chosen_temperature"] = result.chosen_temperature;
  j["proj_from_distillation"] = result.proj_from_distillation;
  j["trainer"] = nlohmann::json::parse(t.ToJson());
  const auto& v = result.validation;
  j["validation"] = {{"pairs", v.pairs},
                     {"mnn_matches", v.mnn_matches},
                     {"mnn_precision", v.mnn_precision},
                     {"mnn_near", v.mnn_near},
                     {"switch_accuracy", v.switch_accuracy},
                     {"temperatures", options_.assignment_temperatures},
                     {"assign_matches", v.assign_matches},
                     {"assign_precision", v.assign_precision},
                     {"assign_near", v.assign_near},
                     {"mapped_matches", v.mapped_matches},
                     {"mapped_precision", v.mapped_precision},
                     {"mapped_near", v.mapped_near}};
  std::ofstream((out / "stage.json").string()) << j.dump(2) << "\n";
  return result;
}

}  // namespace rcm
