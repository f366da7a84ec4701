// Training checkpoints in safetensors, for exact resume: the model's
// parameters and buffers (float32, bit-exact), AdamW's per-parameter state
// (exp_avg, exp_avg_sq, max_exp_avg_sq, step), the step counter and the
// elapsed time, with the run's options as metadata. The learning-rate
// schedule and every random draw are functions of (options, step), so the
// step is all the scheduler and RNG state there is.
//
// Keys: "model/<name>", "optim/<name>/exp_avg" | "/exp_avg_sq" |
// "/max_exp_avg_sq" | "/step" (I64 [1]), "trainer/step" (I64 [1]),
// "trainer/elapsed_seconds" (F64 [1]). Metadata "format" = "rcm-train-checkpoint-1".
//
// Also the export of trained weights for inference: exactly the model's
// state dict, F16, loadable by LoadRcmModel.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <torch/torch.h>

#include "rcm/model/rcm_model.h"

namespace rcm {

// The trainable parameters the optimizer holds, by their state-dict names.
using NamedParameters = std::vector<std::pair<std::string, torch::Tensor>>;

struct CheckpointInfo {
  int64_t step = 0;              // optimizer updates done
  double elapsed_seconds = 0;    // training time so far, over all resumes
  std::map<std::string, std::string> metadata;  // options etc. (string -> string)
};

// Writes a checkpoint atomically (tmp + rename).
void SaveCheckpoint(const std::string& path, const torch::nn::Module& model,
                    const NamedParameters& optimized, const torch::optim::AdamW& optimizer,
                    const CheckpointInfo& info);

// Restores model and optimizer from a checkpoint written by SaveCheckpoint.
// Strict: every model tensor and the optimizer state of every parameter in
// `optimized` that has state must be present with the right shape, and no
// others (rcm::Error naming the key otherwise); the model's tensors are
// loaded before the optimizer is touched, so a failed load leaves the
// optimizer as it was. `optimized` must be the optimizer's parameters, in
// its order.
CheckpointInfo LoadCheckpoint(const std::string& path, torch::nn::Module& model,
                              const NamedParameters& optimized, torch::optim::AdamW& optimizer);

// The metadata of a checkpoint, without loading its tensors into anything.
CheckpointInfo ReadCheckpointInfo(const std::string& path);

// The checkpoints of a run: <dir>/step_<8 digits>.safetensors, the newest
// named in <dir>/latest (one line, written atomically); the last `keep` are
// kept.
class CheckpointDir {
 public:
  CheckpointDir(std::string dir, int keep);
  // The path for the checkpoint of `step`.
  std::string PathFor(int64_t step) const;
  // Call after writing PathFor(step): points `latest` at it and deletes all
  // but the newest `keep` checkpoints.
  void Commit(int64_t step);
  // The newest checkpoint, or nullopt if there is none.
  std::optional<std::string> Latest() const;
  const std::string& dir() const { return dir_; }

 private:
  std::string dir_;
  int keep_;
};

// Writes the model's state dict (parameters and buffers, exactly the keys
// LoadRcmModel expects) as F16 safetensors with `metadata` (e.g. variant,
// step), atomically. A tensor with values beyond F16's range (a BatchNorm's
// running variance can be) is kept in float32 rather than turned into inf.
void ExportWeights(const std::string& path, const torch::nn::Module& model,
                   const std::map<std::string, std::string>& metadata = {});

// (LoadRcmModel, rcm/model/rcm_model.h, loads the model part of a checkpoint
// as well as exported weights.)

}  // namespace rcm
