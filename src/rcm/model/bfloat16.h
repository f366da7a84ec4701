// bfloat16 inference (InferenceOptions' precisions, issue 20): copies of
// float32 weights in bfloat16, kept for as long as the weights do not change.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <unordered_map>
#include <vector>

namespace rcm {

// bfloat16 copies of float32 tensors (a model's weights), each made on first
// use and made again once its tensor changes (replaced storage or an in-place
// update, e.g. an optimizer step). Not thread-safe: one per model part, used
// under the model's own serialisation.
class BFloat16Cache {
 public:
  // `weight` as bfloat16, in its memory layout.
  torch::Tensor Get(const torch::Tensor& weight);
  void Clear() { entries_.clear(); }

 private:
  struct Entry {
    const void* data = nullptr;
    int64_t version = -1;
    torch::Tensor copy;
  };
  std::unordered_map<const void*, Entry> entries_;
};

// The storage and version counter of every parameter and buffer of `module`:
// equal for as long as none of them was replaced or updated in place.
std::vector<int64_t> WeightsFingerprint(const torch::nn::Module& module);

// Writes `source`'s parameters and buffers, as bfloat16, into `copy` (a
// module of the same structure: the same names and shapes), 4-D ones in
// channels-last layout (the layout the extractor's convolutions run in).
// Throws rcm::Error naming a tensor the two modules do not share.
void CopyWeightsAsBFloat16(const torch::nn::Module& source, torch::nn::Module& copy);

}  // namespace rcm
