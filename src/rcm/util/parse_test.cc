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

}  // namespace
}  // namespace rcm
