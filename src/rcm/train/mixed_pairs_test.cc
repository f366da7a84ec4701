#include "rcm/train/mixed_pairs.h"

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "rcm/train/synthetic_pair_source.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

std::shared_ptr<const PairSource> Source(int height, int64_t items) {
  SyntheticPairOptions o;
  o.height = height;
  o.items = items;
  return std::make_shared<SyntheticPairSource>(o);
}

// Which source an item came from: the two sources differ in image height.
int Drawn(const TrainingPair& p) { return p.image0.size(1) == 96 ? 0 : 1; }

TEST(MixedPairSource, DrawsTheSecondSourceAtItsShare) {
  MixedPairSource mixed(Source(96, 5), Source(64, 3), 0.3);
  EXPECT_EQ(mixed.size(), 5);
  int second = 0;
  const int n = 400;
  for (int k = 0; k < n; ++k) {
    at::Generator g = at::make_generator<at::CPUGeneratorImpl>(k);
    second += Drawn(mixed.Get(k % 5, g));
  }
  EXPECT_NEAR(second / static_cast<double>(n), 0.3, 0.07);
  EXPECT_NE(mixed.Describe().find("mixed: 0.30 of synthetic"), std::string::npos)
      << mixed.Describe();
}

TEST(MixedPairSource, SameGeneratorStateGivesTheSamePair) {
  MixedPairSource mixed(Source(96, 5), Source(64, 3), 0.5);
  for (int k = 0; k < 10; ++k) {
    at::Generator a = at::make_generator<at::CPUGeneratorImpl>(100 + k);
    at::Generator b = at::make_generator<at::CPUGeneratorImpl>(100 + k);
    const TrainingPair p = mixed.Get(k % 5, a), q = mixed.Get(k % 5, b);
    ASSERT_EQ(Drawn(p), Drawn(q));
    EXPECT_TRUE(torch::equal(p.image0, q.image0));
    EXPECT_TRUE(torch::equal(p.image1, q.image1));
  }
}

TEST(MixedPairSource, ShareZeroAndOneUseOneSource) {
  MixedPairSource none(Source(96, 2), Source(64, 2), 0.0);
  MixedPairSource all(Source(96, 2), Source(64, 2), 1.0);
  for (int k = 0; k < 20; ++k) {
    at::Generator g = at::make_generator<at::CPUGeneratorImpl>(k);
    EXPECT_EQ(Drawn(none.Get(k % 2, g)), 0);
    EXPECT_EQ(Drawn(all.Get(k % 2, g)), 1);
  }
}

TEST(MixedPairSource, RefusesBadArguments) {
  EXPECT_THROW(MixedPairSource(nullptr, Source(64, 2), 0.3), Error);
  EXPECT_THROW(MixedPairSource(Source(96, 2), Source(64, 2), 1.5), Error);
  EXPECT_THROW(MixedPairSource(Source(96, 2), Source(64, 2), -0.1), Error);
  MixedPairSource mixed(Source(96, 2), Source(64, 2), 0.3);
  at::Generator g = at::make_generator<at::CPUGeneratorImpl>(0);
  EXPECT_THROW(mixed.Get(2, g), Error);
}

}  // namespace
}  // namespace rcm
