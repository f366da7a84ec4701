#include "rcm/model/kernel_cache.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdlib>
#include <string>

#include "rcm/util/check.h"

namespace rcm {
namespace {

// Restores the capacity a test found, so that tests do not leak settings.
class KernelCacheTest : public testing::Test {
 protected:
  void SetUp() override { original_ = KernelCacheCapacity(); }
  void TearDown() override { SetKernelCacheCapacity(original_); }
  int original_ = 0;
};

TEST_F(KernelCacheTest, SetReturnsThePreviousCapacityAndGetReadsTheNewOne) {
  const int before = KernelCacheCapacity();
  EXPECT_EQ(SetKernelCacheCapacity(64), before);
  EXPECT_EQ(KernelCacheCapacity(), 64);
  EXPECT_EQ(SetKernelCacheCapacity(0), 64);
  EXPECT_EQ(KernelCacheCapacity(), 0);
}

TEST_F(KernelCacheTest, DefaultIsOneDnnsUnlessTheEnvironmentSetsIt) {
  if (std::getenv("ONEDNN_PRIMITIVE_CACHE_CAPACITY") || std::getenv("DNNL_PRIMITIVE_CACHE_CAPACITY")) {
    GTEST_SKIP() << "the environment sets oneDNN's cache capacity";
  }
  EXPECT_EQ(original_, kDefaultKernelCacheCapacity);
}

TEST_F(KernelCacheTest, NegativeCapacityIsRefusedAndLeavesTheSetting) {
  try {
    SetKernelCacheCapacity(-1);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("must be >= 0, got -1"), std::string::npos) << e.what();
  }
  EXPECT_EQ(KernelCacheCapacity(), original_);
}

// Convolutions give the same values with the cache off: every call compiles
// its kernel again, and the kernel is the same.
TEST_F(KernelCacheTest, ConvolutionsGiveTheSameValuesWithTheCacheOff) {
  torch::manual_seed(0);
  const auto x = torch::randn({1, 8, 37, 29});
  const auto w = torch::randn({16, 8, 3, 3});
  const auto cached = torch::conv2d(x, w, {}, 1, 1);
  SetKernelCacheCapacity(0);
  const auto uncached = torch::conv2d(x, w, {}, 1, 1);
  EXPECT_TRUE(torch::equal(cached, uncached));
}

}  // namespace
}  // namespace rcm
