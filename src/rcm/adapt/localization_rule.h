// rcm adapt's rule (docs/localization.md, "The rule"): the held-aside images
// localised in the map of the others with the start weights and with the
// adapted ones, each against its own pose in the map. Pure arithmetic on two
// evaluations (localization_evaluation.h); adapt.cc runs the localisations.
#pragma once

#include <string>

#include "rcm/localization/localization_evaluation.h"

namespace rcm {

struct LocalizationRuleOptions {
  // A held-aside image is placed when its pose is within this many camera
  // spacings (MapCameraSpacing: a reconstructed map has no metres) and this
  // many degrees of its pose in the map.
  double placed_spacings = 0.25;
  double placed_degrees = 2.0;
  // Kept outright when the adapted weights place this many more images.
  int min_more_placed = 2;
  // Otherwise (as many placed or one more) the adapted weights must be
  // closer on the images both place, by a one-sided sign test at this level:
  // a few updates that change nothing real still move each image's error
  // up or down (a 3-step run on entry-P10's 4 held-aside images moved the
  // median by a quarter), so closer on most is not enough by itself.
  double sign_test_level = 0.05;
  void Check() const;
};

struct LocalizationVerdict {
  int queries = 0;
  int placed_start = 0, placed_adapted = 0;
  // Images both weights place, and those among them where the adapted
  // weights' position error is the smaller.
  int both_placed = 0, closer = 0;
  double sign_test_p = 1;  // P(at least `closer` of `both_placed` by chance)
  bool kept = false;
  std::string decision;  // the verdict in a sentence
};

// The one-sided sign test: the chance of at least k heads in n fair tosses
// (1 for n = 0).
double SignTestP(int k, int n);

// Kept when the adapted weights place at least as many held-aside images
// and either min_more_placed more or are closer on those both place (the
// sign test). Throws rcm::Error when the two evaluations are not of the
// same queries or the spacing is not positive.
LocalizationVerdict JudgeByLocalization(const LocalizationEvaluation& start,
                                        const LocalizationEvaluation& adapted, double spacing,
                                        const LocalizationRuleOptions& options = {});

}  // namespace rcm
