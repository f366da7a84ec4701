// The exponential pass of a row softmax on the CPU, in cache: each row of a
// score block s [rows, cols] (contiguous; float32, or bfloat16 as its bits
// in uint16_t) becomes exp(row − max(row)), computed in float32 and stored in
// place in s's format, and the sum of the stored values goes to sums[i]. The
// division is left to the caller (BlockedAttention applies it to the much
// smaller product with v). Two passes over each row against three for the
// library's softmax.
#pragma once

#include <cstdint>

namespace rcm {

// The vector kernels: 8 lanes (AVX2 + FMA) or 16 (AVX-512F). Both compute
// every exponential with the same operations, so they store the same values;
// the row sums differ only in the order of their additions.
enum class ExpRowsKernel { kNone, kAvx2, kAvx512 };

// The widest kernel this CPU (and its operating system) runs, kNone off x86-64.
ExpRowsKernel BestExpRowsKernel();
const char* ExpRowsKernelName(ExpRowsKernel kernel);  // "none", "avx2", "avx512"

// With BestExpRowsKernel(). Throws std::logic_error for kNone (callers check
// BestExpRowsKernel() first and fall back to the library's softmax).
void ExpRows(float* s, int64_t rows, int64_t cols, float* sums);
void ExpRows(uint16_t* s_bf16, int64_t rows, int64_t cols, float* sums);

// With a given kernel (tests and benchmarks compare them); it must be one the
// CPU runs: at most BestExpRowsKernel().
void ExpRows(ExpRowsKernel kernel, float* s, int64_t rows, int64_t cols, float* sums);
void ExpRows(ExpRowsKernel kernel, uint16_t* s_bf16, int64_t rows, int64_t cols, float* sums);

}  // namespace rcm
