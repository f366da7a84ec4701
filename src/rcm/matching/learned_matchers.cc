#include "rcm/matching/learned_matchers.h"

#include "rcm/util/shared_library.h"

namespace rcm {

const LearnedMatcherFactories& LearnedMatchers() {
  // Loaded beside this library (build/lib, or wherever both were installed).
  static const LearnedMatcherFactories* factories = [] {
    void* handle =
        OpenSharedLibrary(FolderOfSharedLibrary(reinterpret_cast<const void*>(&LearnedMatchers)),
                          kLearnedMatchersLibrary, "the learned matchers (RCM, ALIKE)");
    auto entry = reinterpret_cast<LearnedMatchersEntry>(
        SharedLibrarySymbol(handle, kLearnedMatchersLibrary, kLearnedMatchersEntry));
    return entry();
  }();
  return *factories;
}

}  // namespace rcm
