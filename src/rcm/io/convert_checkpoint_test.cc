// Tests scripts/convert_checkpoint.py end to end: fake checkpoints written by
// /usr/bin/python3 + torch, converted, then read back with ReadSafetensors.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "rcm/io/safetensors.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

constexpr const char* kPython = "/usr/bin/python3";

// Writes the fake checkpoints: make_ckpts.py DIR writes DIR/<mode>.ckpt for
// every mode below; exits 3 if torch cannot be imported.
constexpr const char* kMakeCheckpoints = R"PY(
import os, sys, types
try:
    import numpy, torch
except ImportError as e:
    print(e, file=sys.stderr)
    sys.exit(3)

def values(*shape, scale=0.25):
    n = 1
    for s in shape:
        n *= s
    return (torch.arange(n, dtype=torch.float32) * scale - 1.0).reshape(shape)

# A hyper-parameter object whose classes live in a module the converter cannot
# import (like Lightning's AttributeDict or a yacs CfgNode).
fake = types.ModuleType("fake_lightning_utils")
class AttributeDict(dict):
    pass
class Config:
    def __init__(self):
        self.lr = 1e-3
AttributeDict.__module__ = Config.__module__ = "fake_lightning_utils"
fake.AttributeDict, fake.Config = AttributeDict, Config
sys.modules["fake_lightning_utils"] = fake

out = sys.argv[1]
torch.save({
    "epoch": 7, "global_step": 1000, "pytorch-lightning_version": "1.3.5",
    "state_dict": {
        "matcher.extractor.conv1.weight": values(2, 1, 3, 3),
        "matcher.extractor.bn1.num_batches_tracked": torch.tensor(123, dtype=torch.int64),
        "matcher.assign.temp": torch.tensor(0.5),
        "loss.weight": torch.ones(3),
    },
    "optimizer_states": [{"state": {0: {"exp_avg": torch.zeros(2, 1, 3, 3)}},
                          "param_groups": [{"lr": 1e-3}]}],
    "lr_schedulers": [{"last_epoch": 7}],
    "callbacks": {"ModelCheckpoint": {"best_model_score": torch.tensor(0.9)}},
    "hyper_parameters": AttributeDict(config=Config(), batch_size=4),
}, os.path.join(out, "lightning.ckpt"))
torch.save({"extractor.conv5a.weight": values(4, 2),
            "extractor.bn.num_batches_tracked": torch.tensor(5),
            "extractor.bn.running_var": values(3, scale=0.5) + 2.0},
           os.path.join(out, "bare_lite.ckpt"))
torch.save({"epoch": 1, "state_dict": {}, "optimizer_states": []},
           os.path.join(out, "no_tensors.ckpt"))
torch.save([torch.ones(2)], os.path.join(out, "list.ckpt"))
)PY";

// The values make_ckpts.py's values() produces.
torch::Tensor Values(std::vector<std::int64_t> shape, double scale = 0.25) {
  std::int64_t n = 1;
  for (auto s : shape) n *= s;
  return (torch::arange(n, torch::kFloat32) * scale - 1.0).reshape(shape);
}

std::string Quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += (c == '\'') ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

class ConvertCheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const char* source_dir = std::getenv("RCM_SOURCE_DIR");
    if (source_dir == nullptr) GTEST_SKIP() << "RCM_SOURCE_DIR is not set (ctest sets it)";
    script_ = fs::path(source_dir) / "scripts" / "convert_checkpoint.py";
    ASSERT_TRUE(fs::exists(script_)) << script_;
    dir_ = testing::TempDir("convert_checkpoint");
    std::ofstream(dir_ / "make_ckpts.py") << kMakeCheckpoints;
    std::string err;
    const int status = Python({(dir_ / "make_ckpts.py").string(), dir_.string()}, &err);
    if (status == 3) {
      GTEST_SKIP() << kPython << " cannot import torch and numpy (apt install python3-torch "
                   << "python3-numpy): " << err;
    }
    ASSERT_EQ(status, 0) << err;
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }

  // Runs python with `args`; returns the exit status, stderr in *err.
  int Python(const std::vector<std::string>& args, std::string* err = nullptr) {
    std::string cmd = std::string(kPython);
    for (const auto& a : args) cmd += " " + Quote(a);
    const fs::path err_path = dir_ / "stderr.txt";
    cmd += " > " + Quote((dir_ / "stdout.txt").string()) + " 2> " + Quote(err_path.string());
    const int status = std::system(cmd.c_str());
    if (err != nullptr) *err = ReadText(err_path);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

  // A checkpoint make_ckpts.py wrote: "lightning", "bare_lite", "no_tensors", "list".
  fs::path Checkpoint(const std::string& mode) const { return dir_ / (mode + ".ckpt"); }

  int Convert(std::vector<std::string> args, std::string* err = nullptr) {
    args.insert(args.begin(), script_.string());
    return Python(args, err);
  }

  fs::path script_;
  fs::path dir_;
};

TEST_F(ConvertCheckpointTest, ConvertsALightningCheckpoint) {
  const fs::path ckpt = Checkpoint("lightning");
  const fs::path out = dir_ / "rcm.safetensors";
  std::string err;
  ASSERT_EQ(Convert({ckpt.string(), out.string()}, &err), 0) << err;
  EXPECT_FALSE(fs::exists(out.string() + ".tmp"));

  const SafetensorsFile file = ReadSafetensors(out.string());
  std::vector<std::string> keys;
  for (const auto& [key, t] : file.tensors) keys.push_back(key);
  // Prefix stripped; optimizer, callbacks and the non-matcher tensor gone.
  EXPECT_EQ(keys, (std::vector<std::string>{"assign.temp", "extractor.bn1.num_batches_tracked",
                                            "extractor.conv1.weight"}));
  const auto& w = file.tensors.at("extractor.conv1.weight");
  EXPECT_EQ(w.scalar_type(), torch::kFloat32);
  EXPECT_TRUE(torch::equal(w, Values({2, 1, 3, 3})));
  const auto& n = file.tensors.at("extractor.bn1.num_batches_tracked");
  EXPECT_EQ(n.scalar_type(), torch::kInt64);
  EXPECT_EQ(n.dim(), 0);
  EXPECT_EQ(n.item<std::int64_t>(), 123);
  EXPECT_EQ(file.tensors.at("assign.temp").item<float>(), 0.5f);
  EXPECT_EQ(file.metadata.at("variant"), "rcm");
  EXPECT_EQ(file.metadata.at("source"), "lightning.ckpt");
}

TEST_F(ConvertCheckpointTest, BareStateDictToHalfDetectsLite) {
  const fs::path ckpt = Checkpoint("bare_lite");
  const fs::path out = dir_ / "lite.safetensors";
  std::string err;
  ASSERT_EQ(Convert({"--dtype", "f16", ckpt.string(), out.string()}, &err), 0) << err;
  SafetensorsFile file = ReadSafetensors(out.string());
  EXPECT_EQ(file.metadata.at("variant"), "lite");
  ASSERT_EQ(file.tensors.size(), 3u);
  const auto& w = file.tensors.at("extractor.conv5a.weight");
  EXPECT_EQ(w.scalar_type(), torch::kFloat16);
  EXPECT_TRUE(torch::equal(w.to(torch::kFloat32), Values({4, 2})));  // exact in half
  EXPECT_TRUE(torch::equal(file.tensors.at("extractor.bn.running_var").to(torch::kFloat32),
                           Values({3}, 0.5) + 2.0));
  EXPECT_EQ(file.tensors.at("extractor.bn.num_batches_tracked").scalar_type(), torch::kInt64);

  // An explicit variant wins (with a warning).
  ASSERT_EQ(Convert({"--variant", "rcm", "--force", ckpt.string(), out.string()}, &err), 0) << err;
  EXPECT_NE(err.find("warning"), std::string::npos) << err;
  file = ReadSafetensors(out.string());
  EXPECT_EQ(file.metadata.at("variant"), "rcm");
  EXPECT_EQ(file.tensors.at("extractor.conv5a.weight").scalar_type(), torch::kFloat32);
}

TEST_F(ConvertCheckpointTest, RefusesToOverwriteWithoutForce) {
  const fs::path ckpt = Checkpoint("bare_lite");
  const fs::path out = dir_ / "exists.safetensors";
  std::ofstream(out) << "keep me";
  std::string err;
  EXPECT_EQ(Convert({ckpt.string(), out.string()}, &err), 1);
  EXPECT_NE(err.find("--force"), std::string::npos) << err;
  EXPECT_EQ(ReadText(out), "keep me");
  ASSERT_EQ(Convert({"--force", ckpt.string(), out.string()}, &err), 0) << err;
  EXPECT_EQ(ReadSafetensors(out.string()).tensors.size(), 3u);
}

TEST_F(ConvertCheckpointTest, BadInputsFailWithAMessage) {
  const fs::path out = dir_ / "out.safetensors";
  std::string err;
  EXPECT_EQ(Convert({(dir_ / "missing.ckpt").string(), out.string()}, &err), 1);
  EXPECT_NE(err.find("missing.ckpt' does not exist"), std::string::npos) << err;

  const fs::path corrupt = dir_ / "corrupt.ckpt";
  std::ofstream(corrupt) << "this is not a torch checkpoint at all";
  EXPECT_EQ(Convert({corrupt.string(), out.string()}, &err), 1);
  EXPECT_NE(err.find("not a readable torch checkpoint"), std::string::npos) << err;

  EXPECT_EQ(Convert({Checkpoint("no_tensors").string(), out.string()}, &err), 1);
  EXPECT_NE(err.find("no 'matcher.' tensors"), std::string::npos) << err;

  EXPECT_EQ(Convert({Checkpoint("list").string(), out.string()}, &err), 1);
  EXPECT_NE(err.find("holds a list"), std::string::npos) << err;

  EXPECT_EQ(Convert({Checkpoint("bare_lite").string(), (dir_ / "no" / "x.st").string()}, &err), 1);
  EXPECT_NE(err.find("does not exist"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(err.find("Traceback"), std::string::npos) << err;
}

}  // namespace
}  // namespace rcm
