// rcm localize's text readers: hloc's query list and results file, on the
// same input.
#include <cstdint>

#include "fuzz_util.h"
#include "rcm/localization/localizer.h"
#include "rcm/localization/query_list.h"
#include "rcm/util/check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = rcm::fuzz::WriteInput(data, size, "_queries.txt");
  try {
    for (const auto& q : rcm::ReadQueryList(path)) {
      rcm::PinholeIntrinsics k;
      (void)rcm::UndistortToPinhole(q.camera, {{10.f, 20.f}, {0.f, 0.f}}, &k);
    }
  } catch (const rcm::Error&) {
  }
  try {
    (void)rcm::ReadLocalizationResults(path);
  } catch (const rcm::Error&) {
  }
  return 0;
}
