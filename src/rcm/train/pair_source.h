// Where training pairs come from: one interface for every source (synthetic
// homography pairs from photos, depth + pose pairs), so that the trainer and
// its data-loading threads do not care which.
#pragma once

#include <cstdint>
#include <string>

#include <torch/torch.h>

#include "rcm/train/supervision.h"

namespace rcm {

// One pair with exact ground truth.
struct TrainingPair {
  torch::Tensor image0;   // [1, H0, W0] float32 in [0, 1], grayscale
  torch::Tensor image1;   // [1, H1, W1]
  PairGeometry geometry;  // homography or depth + pose, in the images' pixels
  std::string name;       // where it came from (photo, scene), for logs
};

class PairSource {
 public:
  virtual ~PairSource() = default;
  // Number of distinct items (photos, recorded pairs); epochs cycle over them.
  virtual int64_t size() const = 0;
  // Item `index` (0 ≤ index < size()), with all randomness drawn from
  // `generator`: the same index and generator state give the same pair.
  // Must be safe to call from several threads at once (the loaders do).
  virtual TrainingPair Get(int64_t index, at::Generator& generator) const = 0;
  // One line for logs and the model card.
  virtual std::string Describe() const = 0;
};

}  // namespace rcm
