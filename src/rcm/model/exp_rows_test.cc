#include "rcm/model/exp_rows.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace rcm {
namespace {

uint16_t ToBf16(float f) {  // round to nearest even
  uint32_t bits;
  std::memcpy(&bits, &f, sizeof bits);
  bits += 0x7FFFu + ((bits >> 16) & 1u);
  return static_cast<uint16_t>(bits >> 16);
}
float FromBf16(uint16_t b) {
  const uint32_t bits = static_cast<uint32_t>(b) << 16;
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

// Scores of attention's size (|s| up to ~30), with row lengths that leave
// tails for both vector widths.
std::vector<float> Scores(int64_t rows, int64_t cols, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> normal(0.f, 8.f);
  std::vector<float> s(rows * cols);
  for (auto& x : s) x = normal(rng);
  return s;
}

std::vector<ExpRowsKernel> Kernels() {
  std::vector<ExpRowsKernel> out;
  for (auto k : {ExpRowsKernel::kAvx2, ExpRowsKernel::kAvx512}) {
    if (k <= BestExpRowsKernel()) out.push_back(k);
  }
  return out;
}

std::vector<float> Widened(const std::vector<uint16_t>& bf16) {
  std::vector<float> out(bf16.size());
  for (size_t i = 0; i < bf16.size(); ++i) out[i] = FromBf16(bf16[i]);
  return out;
}

// Each row of `got` (what a kernel stored, as floats) is exp(input − the
// row's max) within relative error `tolerance`, and `sums` are the sums of
// the stored values (at least 1: the maximum contributes exp(0)). The
// reference is the exp of the float difference, which the kernel takes (its
// rounding is not the kernel's error).
void ExpectExpMinusMax(const std::vector<float>& input, const std::vector<float>& got,
                       const std::vector<float>& sums, int64_t cols, double tolerance,
                       const std::string& what) {
  for (size_t i = 0; i < sums.size(); ++i) {
    const float* in = input.data() + i * cols;
    float m = -INFINITY;
    for (int64_t j = 0; j < cols; ++j) m = std::max(m, in[j]);
    double stored = 0;
    for (int64_t j = 0; j < cols; ++j) {
      const double want = std::exp(static_cast<double>(in[j] - m));
      EXPECT_NEAR(got[i * cols + j], want, tolerance * want + 1e-37)
          << what << " cols " << cols << " (" << i << ", " << j << ")";
      stored += got[i * cols + j];
    }
    EXPECT_NEAR(sums[i], stored, 1e-6 * stored) << what << " cols " << cols;
    EXPECT_GE(sums[i], 1.f) << what << " cols " << cols;
  }
}

// Every kernel's exponentials are within expf's error of exp(s − max) in
// double precision, and its row sums are the sums of what it stored.
TEST(ExpRowsTest, FloatRowsAreExpMinusMaxAndTheirSums) {
  if (Kernels().empty()) GTEST_SKIP() << "no vector kernel on this CPU";
  for (const int64_t cols : {1, 7, 8, 15, 16, 17, 33, 4800}) {
    const int64_t rows = 5;
    const auto input = Scores(rows, cols, 1);
    for (const auto kernel : Kernels()) {
      auto s = input;
      std::vector<float> sums(rows);
      ExpRows(kernel, s.data(), rows, cols, sums.data());
      ExpectExpMinusMax(input, s, sums, cols, 4e-7, ExpRowsKernelName(kernel));
    }
  }
}

// bf16 scores: the exponentials of the bf16 inputs, rounded to bf16 (8
// significant bits); the sums are of the rounded values. The 8- and 16-lane
// kernels store the same bits.
TEST(ExpRowsTest, BFloat16RowsMatchAcrossKernels) {
  if (Kernels().empty()) GTEST_SKIP() << "no vector kernel on this CPU";
  for (const int64_t cols : {3, 16, 23, 1724}) {
    const int64_t rows = 4;
    const auto input = Scores(rows, cols, 2);
    std::vector<uint16_t> bf16(input.size());
    for (size_t i = 0; i < input.size(); ++i) bf16[i] = ToBf16(input[i]);
    std::vector<std::vector<uint16_t>> stored;
    for (const auto kernel : Kernels()) {
      auto s = bf16;
      std::vector<float> sums(rows);
      ExpRows(kernel, s.data(), rows, cols, sums.data());
      ExpectExpMinusMax(Widened(bf16), Widened(s), sums, cols, 4.5e-3, ExpRowsKernelName(kernel));
      stored.push_back(s);
    }
    for (size_t k = 1; k < stored.size(); ++k) EXPECT_EQ(stored[k], stored[0]) << "cols " << cols;
  }
}

// The float kernels store the same values too (same operations per lane).
TEST(ExpRowsTest, FloatKernelsStoreTheSameValues) {
  if (Kernels().size() < 2) GTEST_SKIP() << "this CPU runs one kernel only";
  const auto input = Scores(3, 101, 3);
  auto a = input, b = input;
  std::vector<float> sa(3), sb(3);
  ExpRows(ExpRowsKernel::kAvx2, a.data(), 3, 101, sa.data());
  ExpRows(ExpRowsKernel::kAvx512, b.data(), 3, 101, sb.data());
  EXPECT_EQ(a, b);
}

TEST(ExpRowsTest, AKernelTheCpuLacksIsRefused) {
  std::vector<float> s(4, 0.f), sums(1);
  EXPECT_THROW(ExpRows(ExpRowsKernel::kNone, s.data(), 1, 4, sums.data()), std::logic_error);
  EXPECT_STRNE(ExpRowsKernelName(BestExpRowsKernel()), "");
}

}  // namespace
}  // namespace rcm
