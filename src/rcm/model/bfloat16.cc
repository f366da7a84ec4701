#include "rcm/model/bfloat16.h"

#include "rcm/util/check.h"

namespace rcm {

namespace {
// Inference tensors keep no version counter; they cannot be updated outside
// InferenceMode either, so their storage identifies them.
int64_t VersionOf(const torch::Tensor& t) { return t.is_inference() ? 0 : t._version(); }
}  // namespace

torch::Tensor BFloat16Cache::Get(const torch::Tensor& weight) {
  Entry& e = entries_[weight.unsafeGetTensorImpl()];
  const void* data = weight.data_ptr();
  const int64_t version = VersionOf(weight);
  if (!e.copy.defined() || e.data != data || e.version != version) {
    e.copy = weight.detach().to(torch::kBFloat16);
    e.data = data;
    e.version = version;
  }
  return e.copy;
}

std::vector<int64_t> WeightsFingerprint(const torch::nn::Module& module) {
  std::vector<int64_t> out;
  auto add = [&out](const torch::Tensor& t) {
    out.push_back(reinterpret_cast<int64_t>(t.defined() ? t.data_ptr() : nullptr));
    out.push_back(t.defined() ? VersionOf(t) : -1);
  };
  for (const auto& p : module.named_parameters()) add(p.value());
  for (const auto& b : module.named_buffers()) add(b.value());
  return out;
}

void CopyWeightsAsBFloat16(const torch::nn::Module& source, torch::nn::Module& copy) {
  torch::NoGradGuard no_grad;
  auto convert = [](const torch::Tensor& t) {
    auto b = t.detach().to(torch::kBFloat16);
    return t.dim() == 4 ? b.contiguous(torch::MemoryFormat::ChannelsLast) : b.contiguous();
  };
  const auto params = source.named_parameters(), buffers = source.named_buffers();
  auto set = [&](torch::OrderedDict<std::string, torch::Tensor> targets,
                 const torch::OrderedDict<std::string, torch::Tensor>& from, const char* kind) {
    RCM_CHECK(targets.size() == from.size(), "bf16 copy: ", targets.size(), " ", kind, "s against ",
              from.size());
    for (auto& t : targets) {
      const torch::Tensor* s = from.find(t.key());
      RCM_CHECK(s != nullptr && s->sizes() == t.value().sizes(), "bf16 copy: ", kind, " ", t.key(),
                " differs between the modules");
      // Integer buffers (BatchNorm's num_batches_tracked) stay as they are.
      t.value().set_data(s->is_floating_point() ? convert(*s) : s->detach().clone());
    }
  };
  set(copy.named_parameters(), params, "parameter");
  set(copy.named_buffers(), buffers, "buffer");
}

}  // namespace rcm
