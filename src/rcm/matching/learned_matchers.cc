#include "rcm/matching/learned_matchers.h"

#include "rcm/util/shared_library.h"

#ifndef RCM_LEARNED_LIBRARY_FILE
#define RCM_LEARNED_LIBRARY_FILE "librcm_learned.so"
#endif

namespace rcm {

const LearnedMatcherFactories& LearnedMatchers() {
  // Loaded beside this library (build/lib, or wherever both were installed).
  static const LearnedMatcherFactories* factories = [] {
    void* handle =
        OpenSharedLibrary(FolderOfSharedLibrary(reinterpret_cast<const void*>(&LearnedMatchers)),
                          RCM_LEARNED_LIBRARY_FILE, "the learned matchers (RCM, ALIKE)");
    auto entry = reinterpret_cast<LearnedMatchersEntry>(
        SharedLibrarySymbol(handle, RCM_LEARNED_LIBRARY_FILE, kLearnedMatchersEntry));
    return entry();
  }();
  return *factories;
}

}  // namespace rcm
