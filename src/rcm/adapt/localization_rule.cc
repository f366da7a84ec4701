#include "rcm/adapt/localization_rule.h"

#include <cmath>
#include <iomanip>
#include <sstream>

#include "rcm/util/check.h"

namespace rcm {

void LocalizationRuleOptions::Check() const {
  RCM_CHECK(placed_spacings > 0 && std::isfinite(placed_spacings),
            "rcm adapt: placed_spacings must be > 0, got ", placed_spacings);
  RCM_CHECK(placed_degrees > 0 && std::isfinite(placed_degrees),
            "rcm adapt: placed_degrees must be > 0, got ", placed_degrees);
  RCM_CHECK(min_more_placed >= 1, "rcm adapt: min_more_placed must be >= 1, got ",
            min_more_placed);
  RCM_CHECK(sign_test_level > 0 && sign_test_level < 1,
            "rcm adapt: sign_test_level must be in (0, 1), got ", sign_test_level);
}

double SignTestP(int k, int n) {
  RCM_CHECK(n >= 0 && k >= 0 && k <= n, "sign test of ", k, " of ", n);
  double p = 0, c = 1;  // c = C(n, i)
  for (int i = 0; i <= n; ++i) {
    if (i >= k) p += c;
    c = c * (n - i) / (i + 1);
  }
  return p / std::pow(2.0, n);
}

LocalizationVerdict JudgeByLocalization(const LocalizationEvaluation& start,
                                        const LocalizationEvaluation& adapted, double spacing,
                                        const LocalizationRuleOptions& o) {
  o.Check();
  RCM_CHECK(spacing > 0 && std::isfinite(spacing), "camera spacing must be > 0, got ", spacing);
  RCM_CHECK(start.per_query.size() == adapted.per_query.size(),
            "the two localisations have ", start.per_query.size(), " and ",
            adapted.per_query.size(), " queries");
  const double bound = o.placed_spacings * spacing;
  const auto placed = [&](const LocalizationEvaluation::Query& q) {
    return q.localized && q.position_error_m <= bound && q.rotation_error_deg <= o.placed_degrees;
  };
  LocalizationVerdict v;
  v.queries = static_cast<int>(start.per_query.size());
  for (size_t i = 0; i < start.per_query.size(); ++i) {
    const auto& s = start.per_query[i];
    const auto& a = adapted.per_query[i];
    RCM_CHECK(s.name == a.name, "query ", i, " is ", s.name, " in one localisation and ", a.name,
              " in the other");
    v.placed_start += placed(s);
    v.placed_adapted += placed(a);
    if (placed(s) && placed(a)) {
      ++v.both_placed;
      v.closer += a.position_error_m < s.position_error_m;
    }
  }
  v.sign_test_p = SignTestP(v.closer, v.both_placed);
  const bool more = v.placed_adapted >= v.placed_start + o.min_more_placed;
  const bool closer = v.sign_test_p <= o.sign_test_level;
  v.kept = v.placed_adapted >= v.placed_start && (more || closer);
  std::ostringstream d;
  d << (v.kept ? "kept" : "not kept") << ": " << v.placed_start << " -> " << v.placed_adapted
    << " of " << v.queries << " held-aside images placed (within " << o.placed_spacings
    << " spacings and " << o.placed_degrees << " deg); closer on " << v.closer << " of the "
    << v.both_placed << " both place (sign test p = " << std::setprecision(2) << v.sign_test_p
    << "; the rule asks as many placed and either " << o.min_more_placed
    << " more or p <= " << o.sign_test_level << ")";
  v.decision = d.str();
  return v;
}

}  // namespace rcm
