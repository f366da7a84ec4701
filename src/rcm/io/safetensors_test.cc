#include "rcm/io/safetensors.h"
#include "rcm/io/safetensors_metadata.h"

#include <gtest/gtest.h>

#include <limits>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

// Runs `fn`, expecting an rcm::Error whose message contains every one of `parts`.
void ExpectError(const std::function<void()>& fn, const std::vector<std::string>& parts) {
  try {
    fn();
  } catch (const Error& e) {
    const std::string message = e.what();
    for (const auto& part : parts) {
      EXPECT_NE(message.find(part), std::string::npos)
          << "message \"" << message << "\" does not mention \"" << part << "\"";
    }
    return;
  }
  ADD_FAILURE() << "expected rcm::Error mentioning \"" << (parts.empty() ? "" : parts[0]) << "\"";
}

std::string ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void WriteBytes(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string U64(std::uint64_t v) {
  std::string s;
  for (int i = 0; i < 8; ++i) s.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
  return s;
}

// A raw safetensors file: length prefix, the header text as given, then `data`.
std::string RawFile(const std::string& header, const std::string& data) {
  return U64(header.size()) + header + data;
}

class SafetensorsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::manual_seed(0);
    dir_ = testing::TempDir("safetensors");
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Writes `bytes` to a fresh file and expects ReadSafetensors to fail naming `parts`.
  void ExpectReadError(const std::string& bytes, std::vector<std::string> parts) {
    const fs::path path = dir_ / ("bad" + std::to_string(counter_++) + ".safetensors");
    WriteBytes(path, bytes);
    parts.push_back(path.string());  // every message names the file
    ExpectError([&] { ReadSafetensors(path.string()); }, parts);
  }

  fs::path dir_;
  int counter_ = 0;
};

TEST_F(SafetensorsTest, RoundTripsEveryDtypeScalarsAndEmptyTensors) {
  const std::vector<torch::Dtype> dtypes = {
      torch::kFloat32, torch::kFloat16, torch::kBFloat16, torch::kFloat64, torch::kInt64,
      torch::kInt32,   torch::kInt16,   torch::kInt8,     torch::kUInt8,   torch::kBool};
  std::map<std::string, torch::Tensor> tensors;
  for (const auto dtype : dtypes) {
    const std::string name = SafetensorsDtypeName(dtype);
    const auto opts = torch::TensorOptions().dtype(dtype);
    torch::Tensor full;
    if (dtype == torch::kBool) {
      full = torch::rand({3, 4, 5}) > 0.5;
    } else if (c10::isFloatingType(dtype)) {
      full = torch::randn({3, 4, 5}).to(dtype);
    } else {
      full = torch::randint(-100, 100, {3, 4, 5}).to(dtype);
      if (dtype == torch::kUInt8) full = torch::randint(0, 255, {3, 4, 5}).to(dtype);
    }
    tensors[name + ".full"] = full;
    tensors[name + ".transposed"] = full.transpose(0, 2);   // non-contiguous input
    tensors[name + ".scalar"] = full.flatten()[7].clone();  // shape []
    tensors[name + ".empty"] = torch::empty({0, 4}, opts);
  }
  tensors["I64.extreme"] = torch::tensor(
      {std::numeric_limits<std::int64_t>::min(), std::numeric_limits<std::int64_t>::max()});
  const std::map<std::string, std::string> metadata = {{"variant", "rcm"}, {"note", "héllo \"x\""}};

  const fs::path path = dir_ / "all.safetensors";
  WriteSafetensors(path.string(), tensors, metadata);
  EXPECT_FALSE(fs::exists(path.string() + ".tmp"));

  // Header length is a multiple of 8 and the data starts aligned.
  const std::string bytes = ReadBytes(path);
  ASSERT_GE(bytes.size(), 8u);
  std::uint64_t header_len = 0;
  for (int i = 7; i >= 0; --i)
    header_len = (header_len << 8) | static_cast<unsigned char>(bytes[i]);
  EXPECT_EQ(header_len % 8, 0u);

  const SafetensorsFile file = ReadSafetensors(path.string());
  EXPECT_EQ(file.metadata, metadata);
  ASSERT_EQ(file.tensors.size(), tensors.size());
  for (const auto& [key, expected] : tensors) {
    SCOPED_TRACE(key);
    ASSERT_EQ(file.tensors.count(key), 1u);
    const torch::Tensor& t = file.tensors.at(key);
    EXPECT_EQ(t.scalar_type(), expected.scalar_type());
    EXPECT_EQ(t.sizes(), expected.sizes());
    EXPECT_TRUE(t.is_contiguous());
    EXPECT_TRUE(t.device().is_cpu());
    EXPECT_TRUE(torch::equal(t, expected));
  }
  EXPECT_EQ(file.tensors.at("F32.scalar").dim(), 0);
  EXPECT_EQ(file.tensors.at("F32.empty").numel(), 0);
}

TEST_F(SafetensorsTest, ReadTensorsOwnTheirMemory) {
  const fs::path path = dir_ / "own.safetensors";
  WriteSafetensors(path.string(), {{"a", torch::arange(10, torch::kFloat32)}});
  torch::Tensor a;
  {
    SafetensorsFile file = ReadSafetensors(path.string());
    a = file.tensors.at("a");
  }
  fs::remove(path);
  a.add_(1);  // writable, independent of the file
  EXPECT_TRUE(torch::equal(a, torch::arange(1, 11, torch::kFloat32)));
}

TEST_F(SafetensorsTest, EmptyMapRoundTrips) {
  const fs::path path = dir_ / "empty.safetensors";
  WriteSafetensors(path.string(), {});
  const SafetensorsFile file = ReadSafetensors(path.string());
  EXPECT_TRUE(file.tensors.empty());
  EXPECT_TRUE(file.metadata.empty());
}

TEST_F(SafetensorsTest, OverwritesAnExistingFile) {
  const fs::path path = dir_ / "w.safetensors";
  WriteSafetensors(path.string(), {{"a", torch::ones({100})}});
  WriteSafetensors(path.string(), {{"b", torch::zeros({2})}});
  const SafetensorsFile file = ReadSafetensors(path.string());
  ASSERT_EQ(file.tensors.size(), 1u);
  EXPECT_TRUE(torch::equal(file.tensors.at("b"), torch::zeros({2})));
}

TEST_F(SafetensorsTest, WriteRejectsBadInput) {
  const std::string path = (dir_ / "x.safetensors").string();
  ExpectError([&] { WriteSafetensors(path, {{"t", torch::Tensor()}}); }, {"'t'", "undefined"});
  ExpectError(
      [&] {
        WriteSafetensors(path, {{"__metadata__", torch::ones({1})}});
      },
      {"__metadata__", "reserved"});
  ExpectError([&] { WriteSafetensors(path, {{"", torch::ones({1})}}); }, {"empty key"});
  ExpectError(
      [&] {
        WriteSafetensors(path, {{"c", torch::ones({2}, torch::kComplexFloat)}});
      },
      {"'c'", "ComplexFloat"});
  ExpectError([&] { WriteSafetensors((dir_ / "no" / "such" / "dir.st").string(), {}); },
              {"dir.st", "cannot open"});
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".tmp"));
}

TEST_F(SafetensorsTest, ReadsTheParityWeights) {
  RCM_REQUIRE_SHARED_DIR();
  const fs::path path = testing::SharedDir() / "parity" / "rcm_random_weights.safetensors";
  const SafetensorsFile file = ReadSafetensors(path.string());
  EXPECT_EQ(file.tensors.size(), 257u);
  ASSERT_EQ(file.metadata.count("variant"), 1u);
  EXPECT_EQ(file.metadata.at("variant"), "rcm");
  int num_batches_tracked = 0;
  for (const auto& [key, t] : file.tensors) {
    SCOPED_TRACE(key);
    EXPECT_TRUE(t.is_contiguous());
    if (key.size() > 20 && key.substr(key.size() - 20) == ".num_batches_tracked") {
      EXPECT_EQ(t.scalar_type(), torch::kInt64);
      ++num_batches_tracked;
    } else {
      EXPECT_EQ(t.scalar_type(), torch::kFloat16);
      EXPECT_TRUE(torch::isfinite(t).all().item<bool>());
    }
  }
  EXPECT_GT(num_batches_tracked, 0);
  const torch::Tensor temp = file.tensors.at("assign.assign_attn.temp");
  EXPECT_EQ(temp.dim(), 0);
  EXPECT_NEAR(temp.item<float>(), 0.02f, 1e-4f);
  const torch::Tensor proj = file.tensors.at("assign.assign_attn.proj.weight");
  EXPECT_EQ(proj.sizes(), (std::vector<std::int64_t>{256, 256, 1}));
}

TEST_F(SafetensorsTest, MissingOrUnreadableFile) {
  const std::string missing = (dir_ / "missing.safetensors").string();
  ExpectError([&] { ReadSafetensors(missing); }, {missing, "does not exist"});
  ExpectError([&] { ReadSafetensors(dir_.string()); }, {dir_.string(), "directory"});
}

TEST_F(SafetensorsTest, TruncatedFiles) {
  const fs::path path = dir_ / "valid.safetensors";
  WriteSafetensors(path.string(), {{"a", torch::randn({16})}, {"b", torch::randn({4, 4})}});
  const std::string valid = ReadBytes(path);
  ASSERT_NO_THROW(ReadSafetensors(path.string()));

  ExpectReadError("", {"truncated", "shorter than the 8-byte header length"});
  ExpectReadError(valid.substr(0, 5), {"truncated", "shorter than the 8-byte header length"});
  ExpectReadError(valid.substr(0, 20), {"truncated", "header length"});
  // Cut inside the data: the last tensor runs past the end.
  ExpectReadError(valid.substr(0, valid.size() - 3), {"'b'", "outside the data buffer"});
}

TEST_F(SafetensorsTest, BadHeaderLength) {
  ExpectReadError(U64(1ull << 40) + "{}", {"absurd header length"});
  ExpectReadError(U64(1000) + "{}", {"truncated", "header length 1000"});
}

TEST_F(SafetensorsTest, BadJson) {
  ExpectReadError(RawFile("{\"a\": {\"dtype\": ", ""), {"not valid JSON"});
  ExpectReadError(RawFile("[1, 2]", ""), {"not an object", "array"});
  ExpectReadError(RawFile("{\"a\": 3}", ""), {"'a'", "not a JSON object"});
  ExpectReadError(RawFile("{\"__metadata__\": [\"x\"]}", ""), {"__metadata__", "not an object"});
  ExpectReadError(RawFile("{\"__metadata__\": {\"variant\": 3}}", ""),
                  {"__metadata__", "'variant'", "not a string"});
  const std::string entry = R"({"dtype": "U8", "shape": [1], "data_offsets": [0, 1]})";
  ExpectReadError(RawFile("{\"a\": " + entry + ", \"a\": " + entry + "}", "x"),
                  {"'a'", "appears twice"});
}

// The metadata alone, from the header: what a full read gives, and the
// header's own errors named with the file.
TEST_F(SafetensorsTest, MetadataFromTheHeaderAlone) {
  const fs::path path = dir_ / "meta.safetensors";
  WriteSafetensors(path.string(), {{"a", torch::randn({16})}},
                   {{"match_threshold", "0.1"}, {"step", "1400"}});
  const auto metadata = ReadSafetensorsMetadata(path.string());
  EXPECT_EQ(metadata, ReadSafetensors(path.string()).metadata);
  EXPECT_EQ(metadata.at("match_threshold"), "0.1");
  WriteSafetensors(path.string(), {{"a", torch::randn({16})}});
  EXPECT_TRUE(ReadSafetensorsMetadata(path.string()).empty());
  const auto bad = [&](const std::string& bytes, const std::string& part) {
    const fs::path p = dir_ / ("badmeta" + std::to_string(counter_++) + ".safetensors");
    WriteBytes(p, bytes);
    ExpectError([&] { ReadSafetensorsMetadata(p.string()); }, {p.string(), part});
  };
  bad("abc", "truncated");
  bad(U64(1000) + "{}", "bad header length 1000");
  bad(RawFile("{\"__metadata__\": ", ""), "not valid JSON");
  bad(RawFile("{\"__metadata__\": [1]}", ""), "__metadata__ is not an object");
  bad(RawFile("{\"__metadata__\": {\"x\": 1}}", ""), "'x' is not a string");
  const std::string missing = (dir_ / "none.safetensors").string();
  ExpectError([&] { ReadSafetensorsMetadata(missing); }, {missing, "does not exist"});
}

TEST_F(SafetensorsTest, BadEntries) {
  auto file = [](const std::string& entry, const std::string& data) {
    return RawFile("{\"w\": " + entry + "}", data);
  };
  ExpectReadError(file(R"({"dtype": "F8_E4M3", "shape": [2], "data_offsets": [0, 2]})", "ab"),
                  {"'w'", "unknown dtype 'F8_E4M3'"});
  ExpectReadError(file(R"({"shape": [2], "data_offsets": [0, 2]})", "ab"), {"'w'", "dtype"});
  ExpectReadError(file(R"({"dtype": "U8", "shape": [-2], "data_offsets": [0, 2]})", "ab"),
                  {"'w'", "bad shape"});
  ExpectReadError(file(R"({"dtype": "U8", "shape": [2.5], "data_offsets": [0, 2]})", "ab"),
                  {"'w'", "bad shape"});
  ExpectReadError(file(R"({"dtype": "U8", "shape": 2, "data_offsets": [0, 2]})", "ab"),
                  {"'w'", "shape"});
  ExpectReadError(file(R"({"dtype": "U8", "shape": [2], "data_offsets": [0]})", "ab"),
                  {"'w'", "bad data_offsets"});
  ExpectReadError(file(R"({"dtype": "U8", "shape": [2], "data_offsets": [-1, 1]})", "ab"),
                  {"'w'", "bad data_offsets"});
  ExpectReadError(file(R"({"dtype": "U8", "shape": [2], "data_offsets": [2, 0]})", "ab"),
                  {"'w'", "begin > end"});
  ExpectReadError(file(R"({"dtype": "U8", "shape": [2], "data_offsets": [4, 6]})", "ab"),
                  {"'w'", "outside the data buffer of 2 bytes"});
  // dtype / shape size mismatch: 3 floats need 12 bytes, not 8.
  ExpectReadError(file(R"({"dtype": "F32", "shape": [3], "data_offsets": [0, 8]})", "abcdefgh"),
                  {"'w'", "shape [3]", "F32", "12 bytes", "span 8 bytes"});
  // An element count that overflows 64 bits.
  ExpectReadError(
      file(R"({"dtype": "F32", "shape": [4294967296, 4294967296, 16], "data_offsets": [0, 8]})",
           "abcdefgh"),
      {"'w'", "too many"});
  ExpectReadError(file(R"({"dtype": "BOOL", "shape": [2], "data_offsets": [0, 2]})",
                       std::string("\x01\x02", 2)),
                  {"'w'", "BOOL", "byte value 2"});
}

TEST_F(SafetensorsTest, OverlappingTensors) {
  const std::string header = R"({"a": {"dtype": "F32", "shape": [2], "data_offsets": [0, 8]},)"
                             R"( "b": {"dtype": "F32", "shape": [2], "data_offsets": [4, 12]}})";
  ExpectReadError(RawFile(header, std::string(12, '\0')), {"'a'", "'b'", "overlap"});
  // Empty tensors may sit anywhere, even inside another's range.
  const std::string ok_header =
      R"({"a": {"dtype": "F32", "shape": [2], "data_offsets": [0, 8]},)"
      R"( "e": {"dtype": "F32", "shape": [0, 3], "data_offsets": [4, 4]}})";
  const fs::path path = dir_ / "ok.safetensors";
  WriteBytes(path, RawFile(ok_header, std::string(8, '\0')));
  const SafetensorsFile file = ReadSafetensors(path.string());
  EXPECT_EQ(file.tensors.at("e").sizes(), (std::vector<std::int64_t>{0, 3}));
}

// A tiny model: Linear(3, 2) then BatchNorm1d(2).
struct TinyNetImpl : torch::nn::Module {
  TinyNetImpl() {
    fc = register_module("fc", torch::nn::Linear(3, 2));
    bn = register_module("bn", torch::nn::BatchNorm1d(2));
  }
  torch::nn::Linear fc{nullptr};
  torch::nn::BatchNorm1d bn{nullptr};
};
TORCH_MODULE(TinyNet);

std::map<std::string, torch::Tensor> RandomWeights() {
  TinyNet net;
  auto weights = StateDict(*net);
  for (auto& [key, t] : weights) {
    if (t.is_floating_point()) t.copy_(torch::randn_like(t));
  }
  weights.at("bn.num_batches_tracked").fill_(7);
  return weights;
}

TEST_F(SafetensorsTest, StateDictListsParametersAndBuffers) {
  TinyNet net;
  const auto state = StateDict(*net);
  std::vector<std::string> keys;
  for (const auto& [key, t] : state) keys.push_back(key);
  EXPECT_EQ(keys,
            (std::vector<std::string>{"bn.bias", "bn.num_batches_tracked", "bn.running_mean",
                                      "bn.running_var", "bn.weight", "fc.bias", "fc.weight"}));
  // Clones: changing them leaves the module alone.
  state.at("fc.weight").fill_(42);
  EXPECT_FALSE(torch::equal(net->fc->weight, state.at("fc.weight")));
  EXPECT_FALSE(state.at("fc.weight").requires_grad());
}

TEST_F(SafetensorsTest, LoadStateDictCopiesEverything) {
  const auto weights = RandomWeights();
  TinyNet net;
  LoadStateDict(*net, weights, "tiny.safetensors");
  for (const auto& [key, t] : StateDict(*net)) {
    SCOPED_TRACE(key);
    EXPECT_TRUE(torch::equal(t, weights.at(key)));
  }
  EXPECT_EQ(net->bn->num_batches_tracked.item<std::int64_t>(), 7);
  EXPECT_TRUE(net->fc->weight.requires_grad());  // still a trainable parameter
}

TEST_F(SafetensorsTest, LoadStateDictUpcastsHalfExactly) {
  const auto half = ToDtype(RandomWeights(), torch::kHalf);
  EXPECT_EQ(half.at("fc.weight").scalar_type(), torch::kHalf);
  EXPECT_EQ(half.at("bn.num_batches_tracked").scalar_type(), torch::kInt64);  // untouched
  // Through a file, as the model code will do it.
  const fs::path path = dir_ / "half.safetensors";
  WriteSafetensors(path.string(), half, {{"variant", "tiny"}});
  const SafetensorsFile file = ReadSafetensors(path.string());
  TinyNet net;
  LoadStateDict(*net, file.tensors, path.string());
  EXPECT_EQ(net->fc->weight.scalar_type(), torch::kFloat32);
  EXPECT_TRUE(torch::equal(net->fc->weight, half.at("fc.weight").to(torch::kFloat32)));
  EXPECT_TRUE(torch::equal(net->bn->running_var, half.at("bn.running_var").to(torch::kFloat32)));

  auto bf16 = ToDtype(RandomWeights(), torch::kBFloat16);
  LoadStateDict(*net, bf16, "bf16");
  EXPECT_TRUE(torch::equal(net->fc->bias, bf16.at("fc.bias").to(torch::kFloat32)));
  ExpectError([&] { ToDtype(bf16, torch::kInt32); }, {"not a floating-point dtype"});
}

TEST_F(SafetensorsTest, LoadStateDictMissingKey) {
  auto weights = RandomWeights();
  weights.erase("bn.running_var");
  TinyNet net;
  const auto before = StateDict(*net);
  ExpectError([&] { LoadStateDict(*net, weights, "tiny.safetensors"); },
              {"tiny.safetensors", "'bn.running_var'", "lack 1"});
  // Nothing was copied.
  EXPECT_TRUE(torch::equal(net->fc->weight, before.at("fc.weight")));
}

TEST_F(SafetensorsTest, LoadStateDictUnexpectedKeys) {
  auto weights = RandomWeights();
  weights["extra.weight"] = torch::ones({1});
  TinyNet net;
  ExpectError([&] { LoadStateDict(*net, weights, "tiny.safetensors"); },
              {"tiny.safetensors", "'extra.weight'", "unexpected"});
  for (int i = 0; i < 7; ++i) weights["more." + std::to_string(i)] = torch::ones({1});
  ExpectError([&] { LoadStateDict(*net, weights, "tiny.safetensors"); },
              {"hold 8 tensor(s)", "'extra.weight'", "and 3 more"});
}

TEST_F(SafetensorsTest, LoadStateDictWrongShapeOrDtype) {
  auto weights = RandomWeights();
  weights["fc.weight"] = torch::zeros({3, 2});
  TinyNet net;
  ExpectError([&] { LoadStateDict(*net, weights, "tiny.safetensors"); },
              {"tiny.safetensors", "'fc.weight'", "shape [3, 2]", "expects [2, 3]"});
  weights = RandomWeights();
  weights["bn.num_batches_tracked"] = torch::zeros({}, torch::kFloat32);
  ExpectError([&] { LoadStateDict(*net, weights, "tiny.safetensors"); },
              {"'bn.num_batches_tracked'", "Float", "Long"});
  weights = RandomWeights();
  weights["bn.weight"] = torch::Tensor();
  ExpectError([&] { LoadStateDict(*net, weights, "tiny.safetensors"); },
              {"'bn.weight'", "undefined"});
}

TEST_F(SafetensorsTest, LoadStateDictRefusesNanAndInfNamingTheTensor) {
  TinyNet net;
  const auto before = net->named_parameters()["fc.weight"].clone();
  for (const float bad : {std::numeric_limits<float>::quiet_NaN(),
                          std::numeric_limits<float>::infinity()}) {
    auto weights = RandomWeights();
    weights["fc.weight"][1][2] = bad;
    ExpectError([&] { LoadStateDict(*net, weights, "tiny.safetensors"); },
                {"tiny.safetensors", "'fc.weight'", "1 NaN or infinite value"});
  }
  EXPECT_TRUE(torch::equal(net->named_parameters()["fc.weight"], before));  // nothing copied
}

TEST_F(SafetensorsTest, LoadStateDictIntoLinearWithoutBias) {
  torch::nn::Linear fc(torch::nn::LinearOptions(3, 2).bias(false));
  const std::map<std::string, torch::Tensor> weights = {{"weight", torch::ones({2, 3})}};
  LoadStateDict(*fc, weights, "nobias");
  EXPECT_TRUE(torch::equal(fc->weight, torch::ones({2, 3})));
}

}  // namespace
}  // namespace rcm
