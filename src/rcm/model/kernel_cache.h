// oneDNN, the library LibTorch runs CPU convolutions on (and LinearForward's
// 1x1 convolutions, layers.h), compiles a kernel for every convolution shape
// it meets and keeps up to 1024 of them in one process-wide cache. A program
// matching images of many sizes keeps replacing them (about 40 per pair; the
// fine stage's shapes change with every match count), and the cached kernels
// fragment glibc's arenas: the resident memory grows for as long as the
// program runs (about 700 MB over 1000 mixed-size pairs), while with the cache
// off it is flat (docs/robustness.md, "Soak"). The setting is process-wide,
// like torch::set_num_threads, so rcm never changes it itself: a long-lived
// program that sees many image sizes calls SetKernelCacheCapacity(0) once
// (5-25 % slower on a stream of one size, where the cache hits).
#pragma once

namespace rcm {

// oneDNN's default capacity (kernels).
inline constexpr int kDefaultKernelCacheCapacity = 1024;

// Sets the capacity of oneDNN's kernel cache (0 turns it off: every call
// compiles its kernels again) and returns the capacity it had. Lowering it
// evicts at once. Throws rcm::Error for a negative capacity, or when this
// process's LibTorch exposes no oneDNN with that setting.
int SetKernelCacheCapacity(int capacity);

// The current capacity (throws like SetKernelCacheCapacity).
int KernelCacheCapacity();

}  // namespace rcm
