// Process-wide allocator setting for the executables (the library never
// calls it): keep freed memory for reuse instead of returning it to the
// kernel. Inference allocates and frees tensors of tens to hundreds of
// megabytes; with glibc's defaults each one comes from a fresh mmap whose
// pages all fault on first touch, which on some virtual machines costs more
// than the arithmetic (measured here: 78 MB take 0.5 s to fault in, 0.02 s
// once reused). Library users can get the same with
// GLIBC_TUNABLES=glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=68719476736
#pragma once

#if defined(__GLIBC__)
#include <malloc.h>
#include <sys/mman.h>

#include <cstdint>
#include <cstdlib>
#endif

namespace rcm {

inline void KeepFreedMemoryForReuse() {
#if defined(__GLIBC__)
  mallopt(M_MMAP_MAX, 0);                   // large blocks from the heap, not mmap
  mallopt(M_TRIM_THRESHOLD, 1 << 30);        // never hand the heap's top back early
  mallopt(M_TOP_PAD, 64 << 20);              // grow the heap in large steps
  // The first pages of the heap in 2 MB transparent huge pages (where the
  // kernel allows them on request: /sys/kernel/mm/transparent_hugepage/enabled
  // "madvise" or "always"). A first 640x480 pair touches about 500 MB that the
  // kernel faults in 4 KB at a time: 128,000 faults, about 0.4 s here; with
  // huge pages 11,000. The block is reserved and given back to the heap's top
  // untouched (the trim threshold keeps it), so it costs no memory until used.
  constexpr size_t kHugePageHeap = size_t{768} << 20;
  constexpr uintptr_t kHugePage = uintptr_t{2} << 20;
  if (void* block = std::malloc(kHugePageHeap)) {
    const uintptr_t begin = (reinterpret_cast<uintptr_t>(block) + kHugePage - 1) & ~(kHugePage - 1);
    const uintptr_t end = (reinterpret_cast<uintptr_t>(block) + kHugePageHeap) & ~(kHugePage - 1);
    if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
    std::free(block);
  }
#endif
}

}  // namespace rcm
