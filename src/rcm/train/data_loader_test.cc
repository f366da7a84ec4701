#include "rcm/train/data_loader.h"

#include <gtest/gtest.h>

#include <set>

#include "rcm/train/synthetic_pair_source.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

std::shared_ptr<const PairSource> Pairs(int64_t items, bool fixed) {
  SyntheticPairOptions o;
  o.height = 40;
  o.width = 56;
  o.items = items;
  o.fixed_items = fixed;
  return std::make_shared<SyntheticPairSource>(o);
}

std::vector<Batch> Take(int workers, int64_t first, int count, uint64_t seed = 5) {
  DataLoaderOptions o;
  o.batch_size = 3;
  o.workers = workers;
  o.seed = seed;
  o.prefetch = 2;
  DataLoader loader(Pairs(7, false), o, first);
  std::vector<Batch> out;
  for (int i = 0; i < count; ++i) out.push_back(loader.Next());
  return out;
}

TEST(DataLoaderTest, SameBatchesForAnyWorkerCountAndStart) {
  const auto serial = Take(0, 0, 6);
  for (int workers : {1, 3}) {
    const auto threaded = Take(workers, 0, 6);
    for (size_t i = 0; i < serial.size(); ++i) {
      EXPECT_EQ(threaded[i].step, static_cast<int64_t>(i));
      EXPECT_EQ(threaded[i].names, serial[i].names);
      EXPECT_TRUE(torch::equal(threaded[i].images0, serial[i].images0));
      EXPECT_TRUE(torch::equal(threaded[i].images1, serial[i].images1));
      for (int b = 0; b < 3; ++b) {
        EXPECT_TRUE(torch::equal(threaded[i].geometry[b].H_0to1, serial[i].geometry[b].H_0to1));
      }
    }
  }
  // Starting at step 4 (a resumed run) gives batches 4 and 5 again.
  const auto resumed = Take(2, 4, 2);
  EXPECT_TRUE(torch::equal(resumed[0].images0, serial[4].images0));
  EXPECT_TRUE(torch::equal(resumed[1].images1, serial[5].images1));
  // Another seed, other data.
  EXPECT_FALSE(torch::equal(Take(0, 0, 1, 6)[0].images0, serial[0].images0));
}

TEST(DataLoaderTest, EveryEpochVisitsEveryItemOnce) {
  DataLoaderOptions o;
  o.batch_size = 1;
  o.workers = 0;
  DataLoader loader(Pairs(5, true), o);
  for (int epoch = 0; epoch < 3; ++epoch) {
    std::set<std::string> names;
    for (int i = 0; i < 5; ++i) names.insert(loader.Next().names[0]);
    EXPECT_EQ(names.size(), 5u);
  }
}

TEST(DataLoaderTest, CollatePadsToACommonMultiple) {
  auto gen = at::make_generator<at::CPUGeneratorImpl>(0);
  TrainingPair a = Pairs(1, true)->Get(0, gen);
  SyntheticPairOptions big;
  big.height = 50;
  big.width = 30;
  TrainingPair b = SyntheticPairSource(big).Get(0, gen);
  const Batch batch = CollatePairs({a, b}, 16);
  EXPECT_EQ(batch.images0.sizes(), (std::vector<int64_t>{2, 1, 64, 64}));
  EXPECT_EQ(batch.valid0[0].height, 40);
  EXPECT_EQ(batch.valid0[0].width, 56);
  EXPECT_EQ(batch.valid1[1].height, 50);
  EXPECT_EQ(batch.valid1[1].width, 30);
  using torch::indexing::Slice;
  EXPECT_EQ(batch.images0[1].index({0, Slice(50), Slice()}).abs().sum().item<float>(), 0);
  EXPECT_TRUE(torch::equal(batch.images1[1].index({Slice(), Slice(0, 50), Slice(0, 30)}),
                           b.image1));
  EXPECT_THROW(CollatePairs({}, 16), Error);
}

class Failing : public PairSource {
 public:
  int64_t size() const override { return 3; }
  TrainingPair Get(int64_t index, at::Generator&) const override {
    RCM_CHECK(index != 1, "photo 1 is corrupt");
    TrainingPair p;
    p.image0 = p.image1 = torch::zeros({1, 16, 16});
    p.geometry = PairGeometry::FromHomography(torch::eye(3), {16, 16}, {16, 16});
    return p;
  }
  std::string Describe() const override { return "failing"; }
};

TEST(DataLoaderTest, SourceErrorsReachTheConsumer) {
  DataLoaderOptions o;
  o.batch_size = 3;
  o.workers = 2;
  DataLoader loader(std::make_shared<Failing>(), o);
  try {
    loader.Next();
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("photo 1 is corrupt"), std::string::npos);
  }
}

TEST(DataLoaderTest, SeedsAreSpread) {
  EXPECT_NE(MixSeed(0, 0, 1), MixSeed(0, 1, 1));
  EXPECT_NE(MixSeed(0, 0, 1), MixSeed(0, 0, 2));
  EXPECT_NE(MixSeed(0, 0, 1), MixSeed(1, 0, 1));
  EXPECT_EQ(MixSeed(4, 5, 6), MixSeed(4, 5, 6));
}

}  // namespace
}  // namespace rcm
