#include "rcm/train/mixed_pairs.h"

#include <cstdio>

#include "rcm/util/check.h"

namespace rcm {

MixedPairSource::MixedPairSource(std::shared_ptr<const PairSource> first,
                                 std::shared_ptr<const PairSource> second, double second_share)
    : first_(std::move(first)), second_(std::move(second)), second_share_(second_share) {
  RCM_CHECK(first_ != nullptr && second_ != nullptr, "MixedPairSource needs two sources");
  RCM_CHECK(first_->size() > 0, "MixedPairSource: the first source is empty: ", first_->Describe());
  RCM_CHECK(second_->size() > 0,
            "MixedPairSource: the second source is empty: ", second_->Describe());
  RCM_CHECK(second_share_ >= 0 && second_share_ <= 1, "the mixed share must be in [0, 1], got ",
            second_share_);
}

int64_t MixedPairSource::size() const { return first_->size(); }

TrainingPair MixedPairSource::Get(int64_t index, at::Generator& generator) const {
  RCM_CHECK(index >= 0 && index < size(), "pair index ", index, " outside [0, ", size(), ")");
  // Both draws always, so the chosen source's draws start from the same
  // generator state whichever source is chosen.
  const double u = torch::rand({1}, generator, torch::kDouble).item<double>();
  const int64_t j = torch::randint(second_->size(), {1}, generator, torch::kLong).item<int64_t>();
  if (u < second_share_) return second_->Get(j, generator);
  return first_->Get(index, generator);
}

std::string MixedPairSource::Describe() const {
  char share[32];
  std::snprintf(share, sizeof(share), "%.2f", second_share_);
  char rest[32];
  std::snprintf(rest, sizeof(rest), "%.2f", 1 - second_share_);
  return std::string("mixed: ") + share + " of " + second_->Describe() + " / " + rest + " of " +
         first_->Describe();
}

}  // namespace rcm
