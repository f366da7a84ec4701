#include "rcm/model/rcm_model.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <map>
#include <string>
#include <vector>

namespace rcm {
namespace {

std::vector<std::string> Keys(const std::map<std::string, torch::Tensor>& tensors) {
  std::vector<std::string> keys;
  for (const auto& kv : tensors) keys.push_back(kv.first);
  return keys;
}

std::map<std::string, torch::Tensor> Named(const std::vector<std::string>& keys) {
  std::map<std::string, torch::Tensor> tensors;
  for (const auto& k : keys) tensors[k] = torch::zeros({1});
  return tensors;
}

// The assignment's ratio test on a 3x2 target grid (cells 0-2 the top row,
// 3-5 the bottom) and a dustbin column.
TEST(PeakRatioTest, RivalsAreCellsBeyondTheBestsNeighbours) {
  const auto P = torch::tensor({{0.5f, 0.3f, 0.f, 0.f, 0.f, 0.15f, 0.05f},  // rival: cell 5
                                {0.35f, 0.f, 0.4f, 0.f, 0.f, 0.f, 0.25f},   // rival: cell 0
                                {0.f, 0.f, 0.f, 0.f, 0.6f, 0.f, 0.4f}});    // all neighbours
  const auto summary = SummarizeAssignment(P);
  const auto ids = torch::arange(3, torch::kLong);
  auto passes = [&](float ratio, const torch::Tensor& which) {
    const auto ok = PassesPeakRatio(P, summary.best_j, summary.best_p, which, 3, ratio, 1);
    std::vector<bool> out;
    for (int64_t i = 0; i < ok.size(0); ++i) out.push_back(ok[i].item<bool>());
    return out;
  };
  // The adjacent cell 1 (0.3) is point 0's own peak; cell 5 (0.15) is 0.3 of the best.
  EXPECT_EQ(passes(0.5f, ids), (std::vector<bool>{true, false, true}));
  EXPECT_EQ(passes(0.2f, ids), (std::vector<bool>{false, false, true}));
  // Point 1's rival two cells away holds 0.875 of its best; the dustbin never counts.
  EXPECT_EQ(passes(0.9f, ids), (std::vector<bool>{true, true, true}));
  EXPECT_EQ(passes(0.5f, torch::tensor({1}, torch::kLong)), (std::vector<bool>{false}));
  // Radius 0: point 0's neighbour is a rival too.
  const auto tight = PassesPeakRatio(P, summary.best_j, summary.best_p, ids, 3, 0.5f, 0);
  EXPECT_FALSE(tight[0].item<bool>());
}

TEST(ModelTensorsTest, InferenceWeightsAreKeptAsTheyAre) {
  EXPECT_EQ(Keys(ModelTensors(Named({"assign.temp", "extractor.conv1a.weight"}))),
            (std::vector<std::string>{"assign.temp", "extractor.conv1a.weight"}));
}

TEST(ModelTensorsTest, TrainingCheckpointGivesTheModelWithoutTheOptimizer) {
  EXPECT_EQ(Keys(ModelTensors(Named({"model/assign.temp", "model/extractor.conv1a.weight",
                                     "optim/assign.temp.exp_avg", "trainer/step"}))),
            (std::vector<std::string>{"assign.temp", "extractor.conv1a.weight"}));
}

TEST(ModelTensorsTest, AuthorsCheckpointLosesItsMatcherPrefix) {
  EXPECT_EQ(Keys(ModelTensors(Named({"matcher.assign.temp", "matcher.extractor.conv1a.weight"}))),
            (std::vector<std::string>{"assign.temp", "extractor.conv1a.weight"}));
}

// Only a file whose every key has the prefix is one of the authors': a
// stray "matcher." key beside model names stays, and the strict load names it.
TEST(ModelTensorsTest, MatcherPrefixOnSomeKeysIsLeftForTheStrictLoad) {
  EXPECT_EQ(Keys(ModelTensors(Named({"assign.temp", "matcher.assign.temp"}))),
            (std::vector<std::string>{"assign.temp", "matcher.assign.temp"}));
}

TEST(ModelTensorsTest, NoTensorsGiveNoTensors) {
  EXPECT_TRUE(ModelTensors({}).empty());
}

}  // namespace
}  // namespace rcm
