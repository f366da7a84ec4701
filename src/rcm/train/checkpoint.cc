#include "rcm/train/checkpoint.h"

#include <c10/util/string_utils.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>

#include "rcm/io/safetensors.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

namespace {

constexpr const char* kFormat = "rcm-train-checkpoint-1";

std::string StateKey(const torch::Tensor& p) {
  return c10::guts::to_string(p.unsafeGetTensorImpl());
}

torch::Tensor Scalar64(int64_t v) { return torch::tensor({v}, torch::kLong); }

}  // namespace

void SaveCheckpoint(const std::string& path, const torch::nn::Module& model,
                    const NamedParameters& optimized, const torch::optim::AdamW& optimizer,
                    const CheckpointInfo& info) {
  std::map<std::string, torch::Tensor> tensors;
  for (auto& kv : StateDict(model)) tensors[kCheckpointModelPrefix + kv.first] = kv.second;
  const auto& state = optimizer.state();
  for (const auto& np : optimized) {
    const auto it = state.find(StateKey(np.second));
    if (it == state.end()) continue;  // no update yet
    const auto& s = static_cast<const torch::optim::AdamWParamState&>(*it->second);
    const std::string k = "optim/" + np.first + "/";
    tensors[k + "exp_avg"] = s.exp_avg();
    tensors[k + "exp_avg_sq"] = s.exp_avg_sq();
    if (s.max_exp_avg_sq().defined()) tensors[k + "max_exp_avg_sq"] = s.max_exp_avg_sq();
    tensors[k + "step"] = Scalar64(s.step());
  }
  tensors["trainer/step"] = Scalar64(info.step);
  tensors["trainer/elapsed_seconds"] =
      torch::tensor({info.elapsed_seconds}, torch::TensorOptions().dtype(torch::kDouble));
  auto metadata = info.metadata;
  metadata["format"] = kFormat;
  metadata["step"] = std::to_string(info.step);
  WriteSafetensors(path, tensors, metadata);  // tmp + rename
}

namespace {

CheckpointInfo InfoOf(const SafetensorsFile& file, const std::string& path) {
  const auto fmt = file.metadata.find("format");
  RCM_CHECK(fmt != file.metadata.end() && fmt->second == kFormat, path,
            " is not an rcm training checkpoint (metadata format ",
            fmt == file.metadata.end() ? "missing" : fmt->second, ")");
  const auto step = file.tensors.find("trainer/step");
  RCM_CHECK(step != file.tensors.end(), path, " has no trainer/step");
  CheckpointInfo info;
  info.step = step->second.item<int64_t>();
  const auto el = file.tensors.find("trainer/elapsed_seconds");
  if (el != file.tensors.end()) info.elapsed_seconds = el->second.item<double>();
  info.metadata = file.metadata;
  return info;
}

}  // namespace

CheckpointInfo ReadCheckpointInfo(const std::string& path) {
  return InfoOf(ReadSafetensors(path), path);
}

CheckpointInfo LoadCheckpoint(const std::string& path, torch::nn::Module& model,
                              const NamedParameters& optimized, torch::optim::AdamW& optimizer) {
  const SafetensorsFile file = ReadSafetensors(path);
  const CheckpointInfo info = InfoOf(file, path);

  std::map<std::string, torch::Tensor> model_tensors;
  std::set<std::string> optim_keys;
  for (const auto& kv : file.tensors) {
    if (kv.first.rfind(kCheckpointModelPrefix, 0) == 0) {
      model_tensors[kv.first.substr(std::strlen(kCheckpointModelPrefix))] = kv.second;
    } else if (kv.first.rfind("optim/", 0) == 0) {
      optim_keys.insert(kv.first);
    } else {
      RCM_CHECK(kv.first.rfind("trainer/", 0) == 0, path, ": unexpected tensor ", kv.first);
    }
  }
  // Parse and check the optimizer state before changing anything.
  std::vector<std::pair<std::string, std::unique_ptr<torch::optim::AdamWParamState>>> states;
  for (const auto& np : optimized) {
    const std::string k = "optim/" + np.first + "/";
    const bool has = file.tensors.count(k + "step") > 0;
    if (!has) {
      RCM_CHECK(!file.tensors.count(k + "exp_avg"), path, ": ", k, "exp_avg without step");
      continue;
    }
    auto get = [&](const std::string& name) {
      const auto it = file.tensors.find(k + name);
      RCM_CHECK(it != file.tensors.end(), path, ": missing ", k, name);
      RCM_CHECK(it->second.sizes() == np.second.sizes(), path, ": ", k, name, " has shape ",
                it->second.sizes(), ", the parameter ", np.second.sizes());
      optim_keys.erase(k + name);
      // In the parameter's layout (channels-last convolutions), as AdamW made it.
      return it->second.to(np.second.options()).clone(np.second.suggest_memory_format());
    };
    auto s = std::make_unique<torch::optim::AdamWParamState>();
    s->exp_avg(get("exp_avg"));
    s->exp_avg_sq(get("exp_avg_sq"));
    if (file.tensors.count(k + "max_exp_avg_sq")) s->max_exp_avg_sq(get("max_exp_avg_sq"));
    s->step(file.tensors.at(k + "step").item<int64_t>());
    optim_keys.erase(k + "step");
    states.emplace_back(StateKey(np.second), std::move(s));
  }
  RCM_CHECK(optim_keys.empty(), path, ": optimizer state for a parameter this run does not train: ",
            *optim_keys.begin(), " (was it saved with other --freeze-extractor settings?)");
  LoadStateDict(model, model_tensors, path);
  auto& state = optimizer.state();
  state.clear();
  for (auto& s : states) state[s.first] = std::move(s.second);
  return info;
}

CheckpointDir::CheckpointDir(std::string dir, int keep) : dir_(std::move(dir)), keep_(keep) {
  RCM_CHECK(keep_ >= 1, "keep at least one checkpoint, got ", keep_);
}

std::string CheckpointDir::PathFor(int64_t step) const {
  char name[64];
  std::snprintf(name, sizeof(name), "step_%08lld.safetensors", static_cast<long long>(step));
  return (fs::path(dir_) / name).string();
}

void CheckpointDir::Commit(int64_t step) {
  const std::string path = PathFor(step);
  RCM_CHECK(fs::exists(path), "checkpoint ", path, " was not written");
  const fs::path latest = fs::path(dir_) / "latest";
  const std::string tmp = latest.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << fs::path(path).filename().string() << "\n";
    RCM_CHECK(out.good(), "cannot write ", tmp);
  }
  fs::rename(tmp, latest);
  std::vector<std::string> all;
  const std::regex pattern("step_[0-9]{8}\\.safetensors");
  for (const auto& e : fs::directory_iterator(dir_)) {
    const std::string name = e.path().filename().string();
    if (std::regex_match(name, pattern)) all.push_back(name);
  }
  std::sort(all.begin(), all.end());
  const std::string newest = fs::path(path).filename().string();
  for (size_t i = 0; i + keep_ < all.size(); ++i) {
    if (all[i] != newest) fs::remove(fs::path(dir_) / all[i]);
  }
}

std::optional<std::string> CheckpointDir::Latest() const {
  const fs::path latest = fs::path(dir_) / "latest";
  if (!fs::exists(latest)) return std::nullopt;
  std::ifstream in(latest);
  std::string name;
  std::getline(in, name);
  RCM_CHECK(!name.empty(), latest.string(), " is empty");
  const fs::path path = fs::path(dir_) / name;
  RCM_CHECK(fs::exists(path), latest.string(), " names ", name, ", which does not exist");
  return path.string();
}

void ExportWeights(const std::string& path, const torch::nn::Module& model,
                   const std::map<std::string, std::string>& metadata) {
  auto tensors = StateDict(model);
  for (auto& [key, t] : tensors) {
    if (!t.is_floating_point()) continue;
    // A value beyond F16's range (±65504; e.g. a BatchNorm's running variance
    // in the decoder) would become inf: such a tensor stays float32.
    const torch::Tensor half = t.to(torch::kHalf);
    if (torch::isfinite(half).all().item<bool>() || !torch::isfinite(t).all().item<bool>()) {
      t = half;
    }
  }
  WriteSafetensors(path, tensors, metadata);
}

}  // namespace rcm
