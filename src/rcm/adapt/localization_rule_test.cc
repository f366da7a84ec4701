// rcm adapt's localisation rule on hand-made evaluations: what is placed,
// the sign test, and when the adapted weights are kept.
#include "rcm/adapt/localization_rule.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::ExpectError;
constexpr double kInf = std::numeric_limits<double>::infinity();

// One query per error (position in map units, degrees); an infinite position
// is a query not localised.
LocalizationEvaluation Errors(const std::vector<std::pair<double, double>>& errors) {
  LocalizationEvaluation e;
  for (size_t i = 0; i < errors.size(); ++i) {
    LocalizationEvaluation::Query q;
    q.name = "v" + std::to_string(i) + ".png";
    q.localized = std::isfinite(errors[i].first);
    q.position_error_m = errors[i].first;
    q.rotation_error_deg = q.localized ? errors[i].second : kInf;
    e.per_query.push_back(q);
  }
  e.queries = static_cast<int>(errors.size());
  return e;
}

TEST(SignTestP, IsTheBinomialTail) {
  EXPECT_DOUBLE_EQ(SignTestP(0, 0), 1);
  EXPECT_DOUBLE_EQ(SignTestP(4, 4), 1.0 / 16);
  EXPECT_DOUBLE_EQ(SignTestP(5, 5), 1.0 / 32);
  EXPECT_DOUBLE_EQ(SignTestP(7, 8), 9.0 / 256);
  EXPECT_DOUBLE_EQ(SignTestP(0, 6), 1);
  EXPECT_DOUBLE_EQ(SignTestP(9, 11), (55.0 + 11 + 1) / 2048);
  ExpectError([] { SignTestP(3, 2); }, "sign test of 3 of 2");
}

TEST(JudgeByLocalization, PlacedMeansWithinTheSpacingsAndDegrees) {
  // Spacing 2: placed within 0.5 units and 2 degrees.
  const auto start = Errors({{0.4, 1}, {0.6, 1}, {0.1, 3}, {kInf, 0}});
  const LocalizationVerdict v = JudgeByLocalization(start, start, 2.0);
  EXPECT_EQ(v.queries, 4);
  EXPECT_EQ(v.placed_start, 1);
  EXPECT_EQ(v.placed_adapted, 1);
  EXPECT_EQ(v.both_placed, 1);
  EXPECT_EQ(v.closer, 0);  // equal is not closer
  EXPECT_FALSE(v.kept);
  EXPECT_NE(v.decision.find("not kept: 1 -> 1 of 4 held-aside images placed"), std::string::npos)
      << v.decision;
}

TEST(JudgeByLocalization, CloserOnMostIsNotEnoughWithoutTheSignTest) {
  // Spacing 4: placed within 1 unit. Four of four closer: p = 1/16 > 0.05
  // (the smoke run's case), not kept.
  const auto start = Errors({{0.10, 0.1}, {0.20, 0.1}, {0.30, 0.1}, {0.40, 0.1}});
  const auto closer4 = Errors({{0.09, 0.1}, {0.19, 0.1}, {0.29, 0.1}, {0.39, 0.1}});
  EXPECT_FALSE(JudgeByLocalization(start, closer4, 4.0).kept);
  // Five of five: p = 1/32, kept.
  const auto start5 = Errors({{0.10, 0.1}, {0.20, 0.1}, {0.30, 0.1}, {0.40, 0.1}, {0.2, 0.1}});
  const auto closer5 = Errors({{0.09, 0.1}, {0.19, 0.1}, {0.29, 0.1}, {0.39, 0.1}, {0.1, 0.1}});
  const LocalizationVerdict v = JudgeByLocalization(start5, closer5, 4.0);
  EXPECT_EQ(v.closer, 5);
  EXPECT_DOUBLE_EQ(v.sign_test_p, 1.0 / 32);
  EXPECT_TRUE(v.kept) << v.decision;
  // Closer on all but one fewer placed: not kept.
  auto fewer = closer5;
  fewer.per_query[4].position_error_m = 0.9;
  EXPECT_FALSE(JudgeByLocalization(start5, fewer, 4.0).kept);
}

TEST(JudgeByLocalization, TwoMorePlacedKeepsAndOneMoreDoesNot) {
  // Spacing 4: placed within 1 unit.
  const auto start = Errors({{0.1, 0.1}, {kInf, 0}, {kInf, 0}, {0.2, 0.1}});
  const auto one_more = Errors({{0.2, 0.1}, {0.1, 0.1}, {kInf, 0}, {0.3, 0.1}});
  EXPECT_FALSE(JudgeByLocalization(start, one_more, 4.0).kept);
  const auto two_more = Errors({{0.2, 0.1}, {0.1, 0.1}, {0.1, 0.1}, {0.3, 0.1}});
  const LocalizationVerdict v = JudgeByLocalization(start, two_more, 4.0);
  EXPECT_EQ(v.placed_adapted, 4);
  EXPECT_TRUE(v.kept) << v.decision;
}

TEST(JudgeByLocalization, MismatchedEvaluationsAndBadOptionsAreRefused) {
  const auto a = Errors({{0.1, 0.1}, {0.2, 0.1}});
  ExpectError([&] { JudgeByLocalization(a, Errors({{0.1, 0.1}}), 1.0); },
              "the two localisations have 2 and 1 queries");
  auto renamed = a;
  renamed.per_query[1].name = "other.png";
  ExpectError([&] { JudgeByLocalization(a, renamed, 1.0); }, "query 1 is v1.png in one");
  ExpectError([&] { JudgeByLocalization(a, a, 0.0); }, "camera spacing must be > 0");
  LocalizationRuleOptions bad;
  bad.sign_test_level = 1;
  ExpectError([&] { JudgeByLocalization(a, a, 1.0, bad); }, "sign_test_level must be in (0, 1)");
}

}  // namespace
}  // namespace rcm
