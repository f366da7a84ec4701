#include "rcm/train/training_log.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(TrainingLogTest, CsvAppendsAndResumeDropsLaterRows) {
  const auto dir = testing::TempDir("csv");
  const std::string path = (dir / "log.csv").string();
  {
    CsvLog log(path, {"step", "loss", "val_precision"});
    for (int s = 1; s <= 5; ++s) log.Append({{"step", s}, {"loss", 1.0 / s}});
    log.Append({{"step", 6}, {"loss", 0.1}, {"val_precision", 0.5}});
    EXPECT_THROW(log.Append({{"nope", 1}}), Error);
  }
  CsvTable t = ReadCsv(path);
  ASSERT_EQ(t.rows.size(), 6u);
  EXPECT_EQ(t.rows[1][1], "0.5");
  EXPECT_EQ(t.rows[0][2], "");
  EXPECT_EQ(t.rows[5][2], "0.5");
  {
    CsvLog log(path, {"step", "loss", "val_precision"}, /*keep_through_step=*/3);
    log.Append({{"step", 4}, {"loss", 7}});
  }
  t = ReadCsv(path);
  ASSERT_EQ(t.rows.size(), 4u);
  EXPECT_EQ(t.rows[3][1], "7");
  EXPECT_THROW(CsvLog(path, {"step", "other"}), Error);  // another run's log
  EXPECT_EQ(ReadCsv(path).rows.size(), 4u);
  fs::remove_all(dir);
}

TEST(TrainingLogTest, LossCurveSvgHasAxesLegendAndCurves) {
  const auto dir = testing::TempDir("svg");
  const std::string csv = (dir / "log.csv").string(), svg = (dir / "curve.svg").string();
  {
    CsvLog log(csv, {"step", "loss", "loss_c", "loss_f", "loss_s", "val_precision"});
    for (int s = 1; s <= 200; ++s) {
      std::map<std::string, double> row = {{"step", s},
                                           {"loss", 3 * std::exp(-s / 50.0) + 0.1},
                                           {"loss_c", 2 * std::exp(-s / 50.0) + 0.05},
                                           {"loss_f", 0.5 * std::exp(-s / 80.0) + 0.02},
                                           {"loss_s", 0.0}};  // not drawn on a log axis
      if (s % 50 == 0) row["val_precision"] = s / 250.0;
      log.Append(row);
    }
  }
  WriteLossCurveSvg(csv, svg);
  const std::string text = Slurp(svg);
  EXPECT_NE(text.find("<svg"), std::string::npos);
  EXPECT_NE(text.find("</svg>"), std::string::npos);
  EXPECT_NE(text.find(">loss_c<"), std::string::npos);       // legend
  EXPECT_NE(text.find(">val_precision<"), std::string::npos);
  EXPECT_EQ(text.find(">loss_s<"), std::string::npos);       // all zero: left out
  EXPECT_NE(text.find(">step<"), std::string::npos);          // axis label
  EXPECT_NE(text.find(">200<"), std::string::npos);           // x tick
  EXPECT_NE(text.find("polyline"), std::string::npos);
  LossCurveOptions linear;
  linear.log_y = false;
  linear.smooth = 1;
  WriteLossCurveSvg(csv, svg, linear);
  EXPECT_NE(Slurp(svg).find(">loss_s<"), std::string::npos);
  EXPECT_THROW(WriteLossCurveSvg((dir / "missing.csv").string(), svg), Error);
  fs::remove_all(dir);
}

TEST(TrainingLogTest, FormatDuration) {
  EXPECT_EQ(FormatDuration(12.2), "12s");
  EXPECT_EQ(FormatDuration(460), "7m40s");
  EXPECT_EQ(FormatDuration(3720), "1h02m");
  EXPECT_EQ(FormatDuration(-1), "?");
}

}  // namespace
}  // namespace rcm
