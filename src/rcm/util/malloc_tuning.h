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
#endif

namespace rcm {

inline void KeepFreedMemoryForReuse() {
#if defined(__GLIBC__)
  mallopt(M_MMAP_MAX, 0);                   // large blocks from the heap, not mmap
  mallopt(M_TRIM_THRESHOLD, 1 << 30);        // never hand the heap's top back early
  mallopt(M_TOP_PAD, 64 << 20);              // grow the heap in large steps
#endif
}

}  // namespace rcm
