#include "rcm/train/alike_teacher.h"

#include "rcm/model/alike.h"
#include "rcm/util/check.h"

namespace rcm {

DescriptorTeacher AlikeTeacher(const std::string& weights_path, const torch::Device& device) {
  Alike alike = LoadAlike(weights_path, device);
  return [alike](const torch::Tensor& images) {
    RCM_CHECK(images.dim() == 4 && images.size(1) == 1,
              "the ALIKE teacher takes gray images [B, 1, H, W], got ", images.sizes());
    torch::NoGradGuard no_grad;
    return alike->Forward(images.expand({-1, 3, -1, -1}).contiguous()).descriptor_map;
  };
}

}  // namespace rcm
