// Batches of training pairs for the trainer, built ahead of time on worker
// threads from any PairSource.
//
// Determinism: everything about the batch of step s (which items, and the
// generator each pair is drawn with) is a function of (seed, s) alone, so the
// batches are the same for any number of workers, and a run resumed at step
// s sees exactly the batches an uninterrupted run would have seen.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <exception>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <torch/torch.h>

#include "rcm/train/pair_source.h"

namespace rcm {

// A batch: images padded (zeros, right and bottom) to one size [B, 1, H, W],
// H and W multiples of the model's size multiple; valid* give each image's
// unpadded size, geometry the ground truth in the unpadded pixels.
struct Batch {
  int64_t step = 0;
  torch::Tensor images0, images1;
  std::vector<ImageSize> valid0, valid1;
  std::vector<PairGeometry> geometry;
  std::vector<std::string> names;

  int64_t size() const { return static_cast<int64_t>(geometry.size()); }
  // The batch with its tensors on `device` (geometry included).
  Batch To(const torch::Device& device) const;
};

// Stacks pairs (which may differ in size) into one batch: every image is
// zero-padded to the largest height and width among them, rounded up to a
// multiple of `size_multiple`. Throws rcm::Error on an empty list or an image
// that is not [1, H, W] float.
Batch CollatePairs(const std::vector<TrainingPair>& pairs, int size_multiple);

// splitmix64-style mixing of a run seed with a counter and a stream tag:
// independent, well-spread seeds for per-sample and per-step generators.
uint64_t MixSeed(uint64_t seed, uint64_t counter, uint64_t stream);

// Streams of MixSeed used by the trainer.
enum SeedStream : uint64_t {
  kSeedStreamShuffle = 1,     // the permutation of each epoch
  kSeedStreamSample = 2,      // the generator of each drawn pair
  kSeedStreamStep = 3,        // the generator of each training step (padding, sampling)
  kSeedStreamValidation = 4,  // the validation pairs and their forward pass
};

struct DataLoaderOptions {
  // Pairs per batch.
  int batch_size = 4;
  // Worker threads building batches; 0 builds each batch in Next() itself.
  int workers = 2;
  // Batches built ahead of the one being consumed (per loader).
  int prefetch = 4;
  // The run's seed: with it, the step fixes the batch.
  uint64_t seed = 0;
  // Visit the items in a new random order every epoch (else in index order).
  bool shuffle = true;
  // Images are padded to multiples of this (the model's size multiple).
  int size_multiple = 16;

  void Check() const;
};

// The item (index into the source) and the generator seed of the k-th pair
// drawn by a run (k = step · batch_size + position in the batch): epoch
// k / size visits a permutation of the items fixed by (seed, epoch).
struct SampleDraw {
  int64_t index = 0;
  uint64_t generator_seed = 0;
};

// Yields the batches of steps first_step, first_step + 1, ... in order.
class DataLoader {
 public:
  DataLoader(std::shared_ptr<const PairSource> source, const DataLoaderOptions& options,
             int64_t first_step = 0);
  ~DataLoader();
  DataLoader(const DataLoader&) = delete;
  DataLoader& operator=(const DataLoader&) = delete;

  // The next step's batch (blocks until a worker has built it). An exception
  // thrown by the source while building it is rethrown here.
  Batch Next();

  // Which item and generator the k-th drawn pair uses (thread-safe).
  SampleDraw Draw(int64_t k);
  // Builds the batch of `step` (thread-safe; what the workers run).
  Batch Build(int64_t step);

 private:
  void WorkerLoop();

  std::shared_ptr<const PairSource> source_;
  DataLoaderOptions options_;
  int64_t next_step_;     // the step Next() returns next
  int64_t claimed_step_;  // the first step no worker has claimed yet

  std::mutex mutex_;
  std::condition_variable ready_;  // a batch was finished
  std::condition_variable room_;   // the consumer moved on (room to prefetch)
  bool stop_ = false;
  std::map<int64_t, Batch> done_;
  std::map<int64_t, std::exception_ptr> failed_;
  std::vector<std::thread> workers_;

  std::mutex permutation_mutex_;
  std::map<int64_t, torch::Tensor> permutations_;  // epoch -> permutation (a few cached)
};

}  // namespace rcm
