#include "rcm/train/data_loader.h"

#include <algorithm>

#include "rcm/util/check.h"

namespace rcm {

namespace {

torch::Tensor MaybeTo(const torch::Tensor& t, const torch::Device& device) {
  return t.defined() ? t.to(device) : t;
}

int64_t RoundUp(int64_t x, int64_t m) { return (x + m - 1) / m * m; }

}  // namespace

Batch Batch::To(const torch::Device& device) const {
  Batch b = *this;
  b.images0 = MaybeTo(images0, device);
  b.images1 = MaybeTo(images1, device);
  for (auto& g : b.geometry) {
    g.H_0to1 = MaybeTo(g.H_0to1, device);
    g.depth0 = MaybeTo(g.depth0, device);
    g.depth1 = MaybeTo(g.depth1, device);
    g.K0 = MaybeTo(g.K0, device);
    g.K1 = MaybeTo(g.K1, device);
    g.T_0to1 = MaybeTo(g.T_0to1, device);
    g.T_1to0 = MaybeTo(g.T_1to0, device);
  }
  return b;
}

Batch CollatePairs(const std::vector<TrainingPair>& pairs, int size_multiple) {
  RCM_CHECK(!pairs.empty(), "cannot collate an empty list of pairs");
  RCM_CHECK(size_multiple > 0, "size_multiple must be > 0, got ", size_multiple);
  int64_t h = 0, w = 0;
  for (const auto& p : pairs) {
    for (const auto* im : {&p.image0, &p.image1}) {
      RCM_CHECK(im->defined() && im->dim() == 3 && im->size(0) == 1 &&
                    im->scalar_type() == torch::kFloat,
                "pair ", p.name, ": images must be [1, H, W] float32, got ",
                im->defined() ? im->sizes() : c10::IntArrayRef{});
      h = std::max(h, im->size(1));
      w = std::max(w, im->size(2));
    }
  }
  h = RoundUp(h, size_multiple);
  w = RoundUp(w, size_multiple);
  const int64_t n = static_cast<int64_t>(pairs.size());
  Batch b;
  b.images0 = torch::zeros({n, 1, h, w});
  b.images1 = torch::zeros({n, 1, h, w});
  using torch::indexing::Slice;
  for (int64_t i = 0; i < n; ++i) {
    const auto& p = pairs[i];
    b.images0[i].index_put_({Slice(), Slice(0, p.image0.size(1)), Slice(0, p.image0.size(2))},
                            p.image0);
    b.images1[i].index_put_({Slice(), Slice(0, p.image1.size(1)), Slice(0, p.image1.size(2))},
                            p.image1);
    b.valid0.push_back({p.image0.size(1), p.image0.size(2)});
    b.valid1.push_back({p.image1.size(1), p.image1.size(2)});
    b.geometry.push_back(p.geometry);
    b.names.push_back(p.name);
  }
  return b;
}

uint64_t MixSeed(uint64_t seed, uint64_t counter, uint64_t stream) {
  auto mix = [](uint64_t z) {
    z += 0x9E3779B97F4A7C15ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  };
  return mix(mix(mix(seed) ^ stream) ^ counter);
}

void DataLoaderOptions::Check() const {
  RCM_CHECK(batch_size > 0, "batch_size must be > 0, got ", batch_size);
  RCM_CHECK(workers >= 0, "workers must be >= 0, got ", workers);
  RCM_CHECK(prefetch > 0, "prefetch must be > 0, got ", prefetch);
  RCM_CHECK(size_multiple > 0, "size_multiple must be > 0, got ", size_multiple);
}

DataLoader::DataLoader(std::shared_ptr<const PairSource> source, const DataLoaderOptions& options,
                       int64_t first_step)
    : source_(std::move(source)),
      options_(options),
      next_step_(first_step),
      claimed_step_(first_step) {
  options_.Check();
  RCM_CHECK(source_ != nullptr, "no pair source");
  RCM_CHECK(source_->size() > 0, "the pair source is empty: ", source_->Describe());
  RCM_CHECK(first_step >= 0, "first_step must be >= 0, got ", first_step);
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

DataLoader::~DataLoader() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  room_.notify_all();
  ready_.notify_all();
  for (auto& t : workers_) t.join();
}

SampleDraw DataLoader::Draw(int64_t k) {
  const int64_t n = source_->size();
  const int64_t epoch = k / n, position = k % n;
  SampleDraw d;
  d.generator_seed = MixSeed(options_.seed, static_cast<uint64_t>(k), kSeedStreamSample);
  if (!options_.shuffle) {
    d.index = position;
    return d;
  }
  std::lock_guard<std::mutex> lock(permutation_mutex_);
  auto it = permutations_.find(epoch);
  if (it == permutations_.end()) {
    auto gen = at::make_generator<at::CPUGeneratorImpl>(
        MixSeed(options_.seed, static_cast<uint64_t>(epoch), kSeedStreamShuffle));
    it = permutations_.emplace(epoch, torch::randperm(n, gen, torch::kLong)).first;
    while (permutations_.size() > 4) permutations_.erase(permutations_.begin());
  }
  d.index = it->second[position].item<int64_t>();
  return d;
}

Batch DataLoader::Build(int64_t step) {
  torch::NoGradGuard no_grad;
  std::vector<TrainingPair> pairs;
  for (int i = 0; i < options_.batch_size; ++i) {
    const SampleDraw d = Draw(step * options_.batch_size + i);
    at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(d.generator_seed);
    pairs.push_back(source_->Get(d.index, gen));
  }
  Batch b = CollatePairs(pairs, options_.size_multiple);
  b.step = step;
  return b;
}

void DataLoader::WorkerLoop() {
  for (;;) {
    int64_t step;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      room_.wait(lock, [this] { return stop_ || claimed_step_ < next_step_ + options_.prefetch; });
      if (stop_) return;
      step = claimed_step_++;
    }
    Batch b;
    std::exception_ptr error;
    try {
      b = Build(step);
    } catch (...) {
      error = std::current_exception();
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (error) {
        failed_[step] = error;
      } else {
        done_[step] = std::move(b);
      }
    }
    ready_.notify_all();
  }
}

Batch DataLoader::Next() {
  if (workers_.empty()) return Build(next_step_++);
  std::unique_lock<std::mutex> lock(mutex_);
  const int64_t step = next_step_;
  ready_.wait(lock, [&] { return done_.count(step) > 0 || failed_.count(step) > 0; });
  auto failed = failed_.find(step);
  if (failed != failed_.end()) {
    const auto error = failed->second;
    failed_.erase(failed);
    ++next_step_;
    lock.unlock();
    room_.notify_all();
    std::rethrow_exception(error);
  }
  Batch b = std::move(done_[step]);
  done_.erase(step);
  ++next_step_;
  lock.unlock();
  room_.notify_all();
  return b;
}

}  // namespace rcm
