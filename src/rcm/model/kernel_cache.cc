#include "rcm/model/kernel_cache.h"

#include <dlfcn.h>

#include "rcm/util/check.h"

namespace rcm {
namespace {

// oneDNN's C API (dnnl.h, not shipped by Debian's libtorch-dev): both return
// dnnl_status_t, 0 on success. Looked up at run time because LibTorch loads
// oneDNN as its own dependency (Debian: libdnnl.so.2; other builds link it
// statically and may not export it).
using SetCapacityFn = int (*)(int);
using GetCapacityFn = int (*)(int*);

void* FindSymbol(const char* name) {
  if (void* symbol = dlsym(RTLD_DEFAULT, name)) return symbol;
  // A library loaded with RTLD_LOCAL (the Python module and its dependencies)
  // is not in the global scope: ask the already loaded oneDNN directly.
  for (const char* library : {"libdnnl.so.2", "libdnnl.so.3", "libdnnl.so"}) {
    if (void* handle = dlopen(library, RTLD_NOW | RTLD_NOLOAD)) {
      void* symbol = dlsym(handle, name);
      dlclose(handle);
      if (symbol) return symbol;
    }
  }
  RCM_THROW("this LibTorch exposes no oneDNN kernel cache setting (", name,
            " not found); set ONEDNN_PRIMITIVE_CACHE_CAPACITY in the environment instead");
}

}  // namespace

int KernelCacheCapacity() {
  static const auto get =
      reinterpret_cast<GetCapacityFn>(FindSymbol("dnnl_get_primitive_cache_capacity"));
  int capacity = 0;
  RCM_CHECK(get(&capacity) == 0, "oneDNN refused to report its kernel cache capacity");
  return capacity;
}

int SetKernelCacheCapacity(int capacity) {
  RCM_CHECK(capacity >= 0, "kernel cache capacity must be >= 0, got ", capacity);
  static const auto set =
      reinterpret_cast<SetCapacityFn>(FindSymbol("dnnl_set_primitive_cache_capacity"));
  const int previous = KernelCacheCapacity();
  RCM_CHECK(set(capacity) == 0, "oneDNN refused kernel cache capacity ", capacity);
  return previous;
}

}  // namespace rcm
