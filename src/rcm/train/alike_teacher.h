// ALIKE as the descriptor stage's teacher (issue 18, distillation): its dense
// descriptor map (128 channels, unit length) on the training images, which
// are grayscale: the gray channel is given to all three of ALIKE's RGB inputs.
// Weights: BSD 3-Clause, © 2022 Zhao Xiaoming (../shared/pretrained/LICENSE.alike).
#pragma once

#include <string>

#include <torch/torch.h>

#include "rcm/train/descriptor_trainer.h"

namespace rcm {

// Loads alike-n or alike-l (strictly, rcm/model/alike.h) on `device` and
// returns the teacher: gray [B, 1, H, W] in [0, 1] → descriptor_map
// [B, 128, H, W], computed without gradient. Thread-compatible (one caller).
DescriptorTeacher AlikeTeacher(const std::string& weights_path, const torch::Device& device);

}  // namespace rcm
