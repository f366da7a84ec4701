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

TEST(ModelMetadataTest, CalibratedMaxFineStdIsReadAndChecked) {
  EXPECT_FALSE(CalibratedMaxFineStd({{kMatchThresholdKey, "0.2"}}, "w").has_value());
  EXPECT_FLOAT_EQ(*CalibratedMaxFineStd({{kMaxFineStdKey, "0.75"}}, "w"), 0.75f);
  EXPECT_FLOAT_EQ(*CalibratedMaxFineStd({{kMaxFineStdKey, "0"}}, "w"), 0.f);
  EXPECT_FLOAT_EQ(*CalibratedMaxFineStd({{kMaxFineStdKey, "2.5"}}, "w"), 2.5f);
  for (const std::string bad : {"", "abc", "0.7x", "-0.1", "nan", "inf"}) {
    const std::string error = testing::ErrorOf([&] {
      CalibratedMaxFineStd({{kMaxFineStdKey, bad}}, "w.st");
    });
    EXPECT_NE(error.find("w.st: metadata \"max_fine_std\" must be a finite number >= 0, got \"" +
                         bad + "\""),
              std::string::npos)
        << error;
  }
}

TEST(ModelMetadataTest, CalibratedZoomGapIsReadAndChecked) {
  EXPECT_FALSE(CalibratedZoomGap({{kMaxFineStdKey, "0.65"}}, "w").has_value());
  EXPECT_FLOAT_EQ(*CalibratedZoomGap({{kZoomGapKey, "1.8"}}, "w"), 1.8f);
  EXPECT_FLOAT_EQ(*CalibratedZoomGap({{kZoomGapKey, "0"}}, "w"), 0.f);
  for (const std::string bad : {"", "x", "1", "0.5", "-2", "nan", "inf"}) {
    const std::string error = testing::ErrorOf([&] {
      CalibratedZoomGap({{kZoomGapKey, bad}}, "w.st");
    });
    EXPECT_NE(error.find("w.st: metadata \"zoom_gap\" must be 0 (off) or a finite number > 1, "
                         "got \"" + bad + "\""),
              std::string::npos)
        << error;
  }
}

TEST(ModelMetadataTest, CalibratedEpipolarBandIsReadAndChecked) {
  EXPECT_FALSE(CalibratedEpipolarBand({{kZoomGapKey, "1.8"}}, "w").has_value());
  EXPECT_FLOAT_EQ(*CalibratedEpipolarBand({{kEpipolarBandKey, "8"}}, "w"), 8.f);
  EXPECT_FLOAT_EQ(*CalibratedEpipolarBand({{kEpipolarBandKey, "0"}}, "w"), 0.f);
  for (const std::string bad : {"", "x", "-1", "nan", "inf", "8px"}) {
    const std::string error = testing::ErrorOf([&] {
      CalibratedEpipolarBand({{kEpipolarBandKey, bad}}, "w.st");
    });
    EXPECT_NE(error.find("w.st: metadata \"epipolar_band\" must be a finite number >= 0 (0: "
                         "off), got \"" + bad + "\""),
              std::string::npos)
        << error;
  }
}

TEST(ModelMetadataTest, CalibratedPeakRatioIsReadAndChecked) {
  EXPECT_FALSE(CalibratedPeakRatio({{kEpipolarBandKey, "8"}}, "w").has_value());
  EXPECT_FLOAT_EQ(*CalibratedPeakRatio({{kPeakRatioKey, "0.5"}}, "w"), 0.5f);
  EXPECT_FLOAT_EQ(*CalibratedPeakRatio({{kPeakRatioKey, "1"}}, "w"), 1.f);
  for (const std::string bad : {"", "x", "0", "-0.5", "1.5", "nan"}) {
    const std::string error = testing::ErrorOf([&] {
      CalibratedPeakRatio({{kPeakRatioKey, bad}}, "w.st");
    });
    EXPECT_NE(error.find("w.st: metadata \"peak_ratio\" must be a number in (0, 1] (1: off), got \"" +
                         bad + "\""),
              std::string::npos)
        << error;
  }
}

TEST(ModelMetadataTest, CalibratedRotationSearchBelowIsReadAndChecked) {
  EXPECT_FALSE(CalibratedRotationSearchBelow({{kPeakRatioKey, "0.5"}}, "w").has_value());
  EXPECT_EQ(*CalibratedRotationSearchBelow({{kRotationSearchBelowKey, "50"}}, "w"), 50);
  EXPECT_EQ(*CalibratedRotationSearchBelow({{kRotationSearchBelowKey, "0"}}, "w"), 0);
  EXPECT_EQ(*ReadCalibration({{kRotationSearchBelowKey, "7"}}, "w").rotation_search_below, 7);
  for (const std::string bad : {"", "x", "-1", "2.5", "nan", "1e9"}) {
    const std::string error = testing::ErrorOf([&] {
      CalibratedRotationSearchBelow({{kRotationSearchBelowKey, bad}}, "w.st");
    });
    EXPECT_NE(error.find("w.st: metadata \"rotation_search_below\" must be a whole number >= 0 "
                         "(0: off), got \"" + bad + "\""),
              std::string::npos)
        << error;
  }
}

TEST(ModelMetadataTest, CalibratedSourceOffsetIsReadAndChecked) {
  EXPECT_FALSE(CalibratedSourceOffset({{kZoomGapKey, "1.8"}}, "w").has_value());
  const auto offset = CalibratedSourceOffset({{kSourceOffsetKey, "0.11,-0.42"}}, "w");
  ASSERT_TRUE(offset.has_value());
  EXPECT_FLOAT_EQ((*offset)[0], 0.11f);
  EXPECT_FLOAT_EQ((*offset)[1], -0.42f);
  EXPECT_FLOAT_EQ((*CalibratedSourceOffset({{kSourceOffsetKey, "0,0"}}, "w"))[1], 0.f);
  for (const std::string bad :
       {"", "0.1", "0.1,", ",0.1", "0.1;0.2", "0.1,0.2,0.3", "1.5,0", "0,-2", "a,b", "nan,0"}) {
    const std::string error = testing::ErrorOf([&] {
      CalibratedSourceOffset({{kSourceOffsetKey, bad}}, "w.st");
    });
    EXPECT_NE(error.find("w.st: metadata \"source_offset\" must be two numbers in [-1, 1], "
                         "EVEN,ODD, got \"" + bad + "\""),
              std::string::npos)
        << error;
  }
}

TEST(ModelMetadataTest, ReadFromTheWeightsFile) {
  const auto dir = testing::TempDir("model_metadata");
  const auto path = (dir / "w.safetensors").string();
  WriteSafetensors(path, {{"a", torch::zeros({2})}},
                   {{kMatchThresholdKey, "0.15"}, {kMaxFineStdKey, "0.7"}, {kZoomGapKey, "2"},
                    {kSourceOffsetKey, "0.25,-0.5"}, {kEpipolarBandKey, "8"},
                    {kPeakRatioKey, "0.8"}});
  EXPECT_FLOAT_EQ(*ReadCalibration(path).match_threshold, 0.15f);
  EXPECT_FLOAT_EQ(*ReadCalibration(path).max_fine_std, 0.7f);
  EXPECT_FLOAT_EQ(*ReadCalibration(path).zoom_gap, 2.f);
  EXPECT_FLOAT_EQ((*ReadCalibration(path).source_offset)[0], 0.25f);
  EXPECT_FLOAT_EQ((*ReadCalibration(path).source_offset)[1], -0.5f);
  EXPECT_FLOAT_EQ(*ReadCalibration(path).epipolar_band, 8.f);
  EXPECT_FLOAT_EQ(*ReadCalibration(path).peak_ratio, 0.8f);
  WriteSafetensors(path, {{"a", torch::zeros({2})}});
  EXPECT_FALSE(ReadCalibration(path).match_threshold.has_value());
  EXPECT_FALSE(ReadCalibration(path).max_fine_std.has_value());
  EXPECT_FALSE(ReadCalibration(path).zoom_gap.has_value());
  EXPECT_FALSE(ReadCalibration(path).source_offset.has_value());
  EXPECT_FALSE(ReadCalibration(path).epipolar_band.has_value());
  EXPECT_FALSE(ReadCalibration(path).peak_ratio.has_value());
  testing::ExpectError([&] { ReadCalibration((dir / "no.safetensors").string()); },
                       "no.safetensors");
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace rcm
