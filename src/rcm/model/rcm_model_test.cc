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
