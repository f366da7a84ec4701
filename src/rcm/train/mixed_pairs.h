// A pair source that mixes two others (issue 31 item 2): each item is drawn
// from `second` (e.g. depth + pose pairs from a reconstruction) with
// probability `second_share`, else from `first` (e.g. homography pairs from
// photos), every choice from the caller's generator, so the same index and
// generator state give the same pair.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "rcm/train/pair_source.h"

namespace rcm {

class MixedPairSource : public PairSource {
 public:
  // Throws rcm::Error on a null or empty source or a share outside [0, 1].
  MixedPairSource(std::shared_ptr<const PairSource> first, std::shared_ptr<const PairSource> second,
                  double second_share);

  // The first source's size: epochs follow it.
  int64_t size() const override;
  // Draws u ~ U[0, 1) from `generator`; u < share: an item of `second` drawn
  // uniformly from the generator; else item `index` of `first`. The chosen
  // source then draws its own randomness from the same generator.
  TrainingPair Get(int64_t index, at::Generator& generator) const override;
  // "mixed: <share> of <second> / <1 - share> of <first>".
  std::string Describe() const override;

 private:
  std::shared_ptr<const PairSource> first_, second_;
  double second_share_;
};

}  // namespace rcm
