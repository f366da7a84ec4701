// oneDNN, the library LibTorch runs CPU convolutions on (and LinearForward's
// 1x1 convolutions, layers.h), compiles a kernel for every convolution shape
// it meets and keeps up to 1024 of them in one process-wide cache. A program
// matching images of many sizes fills it: about 40 kernels per pair, and with
// glibc's allocator the resident memory grows by about 700 MB over 1000
// mixed-size pairs (docs/robustness.md, "Soak"). These functions bound it.
// They are process-wide, like torch::set_num_threads: rcm never calls them
// itself; a long-lived program calls SetKernelCacheCapacity once.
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
