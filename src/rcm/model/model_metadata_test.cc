#include "rcm/model/model_metadata.h"

#include <gtest/gtest.h>

#include "rcm/io/safetensors.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

TEST(ModelMetadataTest, CalibratedThresholdIsReadAndChecked) {
  EXPECT_FALSE(CalibratedMatchThreshold({}, "w").has_value());
  EXPECT_FALSE(CalibratedMatchThreshold({{"step", "3"}}, "w").has_value());
  EXPECT_FLOAT_EQ(*CalibratedMatchThreshold({{kMatchThresholdKey, "0.1"}}, "w"), 0.1f);
  EXPECT_FLOAT_EQ(*CalibratedMatchThreshold({{kMatchThresholdKey, "0"}}, "w"), 0.f);
  for (const std::string bad : {"", "abc", "0.1x", "1", "1.5", "-0.1", "nan"}) {
    const std::string error =
        testing::ErrorOf([&] { CalibratedMatchThreshold({{kMatchThresholdKey, bad}}, "w.st"); });
    EXPECT_NE(error.find("w.st: metadata \"match_threshold\" must be a number in [0, 1), got \"" +
                         bad + "\""),
              std::string::npos)
        << error;
  }
}

TEST(ModelMetadataTest, ReadFromTheWeightsFile) {
  const auto dir = testing::TempDir("model_metadata");
  const auto path = (dir / "w.safetensors").string();
  WriteSafetensors(path, {{"a", torch::zeros({2})}}, {{kMatchThresholdKey, "0.15"}});
  EXPECT_FLOAT_EQ(*ReadCalibratedMatchThreshold(path), 0.15f);
  WriteSafetensors(path, {{"a", torch::zeros({2})}});
  EXPECT_FALSE(ReadCalibratedMatchThreshold(path).has_value());
  testing::ExpectError([&] { ReadCalibratedMatchThreshold((dir / "no.safetensors").string()); },
                       "no.safetensors");
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace rcm
