#include "rcm/eval/report.h"

#include <gtest/gtest.h>

#include "rcm/eval/plot.h"
#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

std::vector<HomographyRow> SomeHomographyRows() {
  std::vector<HomographyRow> rows(2);
  rows[0].method = "sift";
  rows[1].method = "orb";
  for (int m = 0; m < 2; ++m) {
    for (int i = 0; i < 4; ++i) {
      HomographyPairResult r;
      r.name = "p" + std::to_string(i);
      r.sequence = i < 2 ? "i_seq" : "v_seq";
      r.corner_error = 0.5 + i + m;
      for (int t = 0; t < kMmaMaxThreshold; ++t) r.mma[t] = std::min(1.0, 0.1 * (t + 1) + 0.1 * m);
      r.num_matches = 100;
      rows[m].results.push_back(r);
    }
  }
  return rows;
}

TEST(Report, HomographyTableAndJson) {
  const auto rows = SomeHomographyRows();
  const std::string table = HomographyTable(rows);
  EXPECT_NE(table.find("acc@3"), std::string::npos);
  EXPECT_NE(table.find("sift (illum.)"), std::string::npos);
  EXPECT_NE(table.find("orb (viewp.)"), std::string::npos);
  const nlohmann::ordered_json j = HomographyJson(rows);
  ASSERT_TRUE(j.contains("sift"));
  EXPECT_EQ(j["sift"]["pairs"], 4);
  EXPECT_DOUBLE_EQ(j["sift"]["acc@1"].get<double>(), 0.25);
  EXPECT_DOUBLE_EQ(j["sift"]["acc@3"].get<double>(), 0.75);
  EXPECT_TRUE(j["sift"].contains("mma@10"));
  EXPECT_TRUE(j["sift"].contains("seconds_per_pair"));
  EXPECT_EQ(j["orb"]["viewpoint"]["pairs"], 2);
  EXPECT_EQ(j["orb"]["illumination"]["pairs"], 2);
}

TEST(Report, PoseTableAndJson) {
  PoseRow row;
  row.method = "akaze";
  for (int i = 0; i < 3; ++i) {
    PosePairResult r;
    r.rotation_error = i;
    r.translation_error = 0;
    r.precision = 0.9;
    row.results.push_back(r);
  }
  const std::string table = PoseTable({row});
  EXPECT_NE(table.find("AUC@10"), std::string::npos);
  EXPECT_NE(table.find("akaze"), std::string::npos);
  const nlohmann::ordered_json j = PoseJson({row});
  EXPECT_NEAR(j["akaze"]["precision"].get<double>(), 90.0, 1e-9);
  EXPECT_TRUE(j["akaze"].contains("auc@5"));
  EXPECT_TRUE(j["akaze"].contains("auc@20"));
  // And back, field by field.
  const PoseSummary s = SummarizePose(row.results);
  const PoseSummary back = PoseSummaryFromJson(j["akaze"]);
  EXPECT_EQ(back.pairs, s.pairs);
  for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(back.auc[i], s.auc[i]);
  EXPECT_DOUBLE_EQ(back.precision, s.precision);
  nlohmann::ordered_json missing = j["akaze"];
  missing.erase("auc@10");
  EXPECT_NE(testing::ErrorOf([&] { PoseSummaryFromJson(missing); }).find("field 'auc@10'"),
            std::string::npos);
}

TEST(Report, PlotsRender) {
  const auto rows = SomeHomographyRows();
  const cv::Mat mma = PlotMma(rows);
  EXPECT_EQ(mma.type(), CV_8UC3);
  EXPECT_EQ(mma.cols, 3 * 640);  // overall, illumination, viewpoint
  EXPECT_EQ(mma.rows, 480);
  EXPECT_FALSE(PlotHomographyAccuracy(rows).empty());
  PoseRow row;
  row.method = "x";
  PosePairResult r;
  r.rotation_error = 3;
  row.results.push_back(r);
  row.results.push_back(FailedPosePair("a b", "e"));
  EXPECT_FALSE(PlotPoseErrorCdf({row}).empty());
  EXPECT_FALSE(PlotPoseErrorCdf({}).empty());

  PlotOptions bad;
  bad.x_max = bad.x_min;
  EXPECT_THROW(RenderLinePlot({}, bad), Error);
  PlotSeries mismatched;
  mismatched.x = {1, 2};
  mismatched.y = {1};
  EXPECT_THROW(RenderLinePlot({mismatched}, PlotOptions{}), Error);
}

TEST(Report, WriteJsonFileNamesMissingFolder) {
  const auto dir = testing::TempDir("report_json");
  WriteJsonFile(dir / "a.json", nlohmann::ordered_json{{"x", 1}});
  EXPECT_TRUE(std::filesystem::exists(dir / "a.json"));
  try {
    WriteJsonFile(dir / "no" / "a.json", nlohmann::ordered_json{});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos);
  }
}

}  // namespace
}  // namespace rcm
