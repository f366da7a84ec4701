#include "rcm/util/parse.h"

#include <gtest/gtest.h>

namespace rcm {
namespace {

TEST(ParseWholeNumber, TakesDecimalWholeNumbersOnly) {
  EXPECT_EQ(ParseWholeNumber("640"), 640);
  EXPECT_EQ(ParseWholeNumber("-3"), -3);
  EXPECT_EQ(ParseWholeNumber("+7"), 7);
  for (const char* bad : {"", " 640", "640 ", "6.4", "64x", "x", "99999999999999999999"}) {
    EXPECT_FALSE(ParseWholeNumber(bad).has_value()) << "'" << bad << "'";
  }
}

TEST(ParseNumber, TakesFiniteNumbersOnly) {
  EXPECT_DOUBLE_EQ(*ParseNumber("0.11"), 0.11);
  EXPECT_DOUBLE_EQ(*ParseNumber("-.42"), -0.42);
  EXPECT_DOUBLE_EQ(*ParseNumber("1e-1"), 0.1);
  EXPECT_DOUBLE_EQ(*ParseNumber("3"), 3.0);
  for (const char* bad : {"", " 1", "1 ", "0.1x", "x", "nan", "inf", "1e999"}) {
    EXPECT_FALSE(ParseNumber(bad).has_value()) << "'" << bad << "'";
  }
}

}  // namespace
}  // namespace rcm
