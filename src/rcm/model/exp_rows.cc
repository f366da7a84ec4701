#include "rcm/model/exp_rows.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define RCM_EXP_ROWS_X86 1
#endif
#if defined(__GNUC__) && !defined(__clang__)
// GCC 12 warns inside its own avx512fintrin.h (the _mm512_undefined_*
// operands of the reductions and conversions): a known false positive.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

namespace rcm {

namespace {

// exp(x) for x <= 0 (inputs below −87.3 give ~1e-38): x = n·ln2 + r with
// |r| <= ln2/2, e^r by Cephes' degree-6 expf polynomial, 2^n from the
// exponent bits. Relative error about 2e-7, like the library's expf. The
// scalar version (row tails) and the vector ones do the same operations,
// fused multiply-adds included, so every lane gives the same value (a NaN
// input gives the smallest value, as the vector max with the bound does).
constexpr float kMinInput = -87.33654f;
constexpr float kLog2e = 1.44269504088896341f;
constexpr float kLn2Hi = 0.693359375f, kLn2Lo = -2.12194440e-4f;
constexpr float kP0 = 1.9875691500e-4f, kP1 = 1.3981999507e-3f, kP2 = 8.3334519073e-3f,
                kP3 = 4.1665795894e-2f, kP4 = 1.6666665459e-1f, kP5 = 5.0000001201e-1f;

inline float ExpNonPositive(float x) {
  x = x >= kMinInput ? x : kMinInput;  // NaN too, as the vector max does
  const float n = std::nearbyint(x * kLog2e);
  float r = std::fma(-n, kLn2Hi, x);
  r = std::fma(-n, kLn2Lo, r);
  float p = kP0;
  for (float c : {kP1, kP2, kP3, kP4, kP5}) p = std::fma(p, r, c);
  p = std::fma(p, r * r, r + 1.0f);
  const uint32_t bits = static_cast<uint32_t>(static_cast<int32_t>(n) + 127) << 23;
  float two_n;
  std::memcpy(&two_n, &bits, sizeof two_n);
  return p * two_n;
}

// bfloat16 <-> float32: a bf16 is the top half of a float32; rounding is to
// nearest, ties to even (the values here are finite).
inline float ToFloat(float f) { return f; }
inline float ToFloat(uint16_t b) {
  const uint32_t bits = static_cast<uint32_t>(b) << 16;
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}
// Stores f at p (bf16: rounded) and returns the value stored.
inline float StoreFloat(float* p, float f) { return *p = f; }
inline float StoreFloat(uint16_t* p, float f) {
  uint32_t bits;
  std::memcpy(&bits, &f, sizeof bits);
  bits += 0x7FFFu + ((bits >> 16) & 1u);
  *p = static_cast<uint16_t>(bits >> 16);
  return ToFloat(*p);
}

#if RCM_EXP_ROWS_X86

// ---- 8 lanes: AVX2 + FMA ----
__attribute__((target("avx2,fma"))) inline __m256 ExpNonPositive8(__m256 x) {
  x = _mm256_max_ps(x, _mm256_set1_ps(kMinInput));
  const __m256 n = _mm256_round_ps(_mm256_mul_ps(x, _mm256_set1_ps(kLog2e)),
                                   _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m256 r = _mm256_fnmadd_ps(n, _mm256_set1_ps(kLn2Hi), x);
  r = _mm256_fnmadd_ps(n, _mm256_set1_ps(kLn2Lo), r);
  __m256 p = _mm256_set1_ps(kP0);
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(kP1));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(kP2));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(kP3));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(kP4));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(kP5));
  p = _mm256_fmadd_ps(p, _mm256_mul_ps(r, r), _mm256_add_ps(r, _mm256_set1_ps(1.0f)));
  const __m256i e =
      _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23);
  return _mm256_mul_ps(p, _mm256_castsi256_ps(e));
}
__attribute__((target("avx2,fma"))) inline __m256 Load8(const float* p) {
  return _mm256_loadu_ps(p);
}
__attribute__((target("avx2,fma"))) inline __m256 Load8(const uint16_t* p) {
  const __m128i h = _mm_loadu_si128(reinterpret_cast<const __m128i*>(p));
  return _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_cvtepu16_epi32(h), 16));
}
// Stores 8 floats at p (bf16: rounded) and returns the values stored.
__attribute__((target("avx2,fma"))) inline __m256 Store8(float* p, __m256 x) {
  _mm256_storeu_ps(p, x);
  return x;
}
__attribute__((target("avx2,fma"))) inline __m256 Store8(uint16_t* p, __m256 x) {
  __m256i bits = _mm256_castps_si256(x);
  const __m256i lsb = _mm256_and_si256(_mm256_srli_epi32(bits, 16), _mm256_set1_epi32(1));
  bits = _mm256_add_epi32(bits, _mm256_add_epi32(lsb, _mm256_set1_epi32(0x7FFF)));
  const __m256i hi = _mm256_srli_epi32(bits, 16);
  const __m128i packed =
      _mm_packus_epi32(_mm256_castsi256_si128(hi), _mm256_extracti128_si256(hi, 1));
  _mm_storeu_si128(reinterpret_cast<__m128i*>(p), packed);
  return _mm256_castsi256_ps(_mm256_slli_epi32(hi, 16));
}

template <typename T>
__attribute__((target("avx2,fma"))) void ExpRowsAvx2(T* s, int64_t rows, int64_t cols,
                                                     float* sums) {
  for (int64_t i = 0; i < rows; ++i) {
    T* row = s + i * cols;
    __m256 vmax = _mm256_set1_ps(-std::numeric_limits<float>::infinity());
    int64_t j = 0;
    for (; j + 8 <= cols; j += 8) vmax = _mm256_max_ps(vmax, Load8(row + j));
    alignas(32) float lanes[8];
    _mm256_store_ps(lanes, vmax);
    float m = lanes[0];
    for (int l = 1; l < 8; ++l) m = std::max(m, lanes[l]);
    for (; j < cols; ++j) m = std::max(m, ToFloat(row[j]));
    const __m256 vm = _mm256_set1_ps(m);
    __m256 vsum = _mm256_setzero_ps();
    for (j = 0; j + 8 <= cols; j += 8) {
      vsum =
          _mm256_add_ps(vsum, Store8(row + j, ExpNonPositive8(_mm256_sub_ps(Load8(row + j), vm))));
    }
    _mm256_store_ps(lanes, vsum);
    float sum = 0;
    for (int l = 0; l < 8; ++l) sum += lanes[l];
    for (; j < cols; ++j) sum += StoreFloat(row + j, ExpNonPositive(ToFloat(row[j]) - m));
    sums[i] = sum;
  }
}

// ---- 16 lanes: AVX-512F ----
__attribute__((target("avx512f"))) inline __m512 ExpNonPositive16(__m512 x) {
  x = _mm512_max_ps(x, _mm512_set1_ps(kMinInput));
  const __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(kLog2e)),
                                        _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(kLn2Hi), x);
  r = _mm512_fnmadd_ps(n, _mm512_set1_ps(kLn2Lo), r);
  __m512 p = _mm512_set1_ps(kP0);
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(kP1));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(kP2));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(kP3));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(kP4));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(kP5));
  p = _mm512_fmadd_ps(p, _mm512_mul_ps(r, r), _mm512_add_ps(r, _mm512_set1_ps(1.0f)));
  const __m512i e =
      _mm512_slli_epi32(_mm512_add_epi32(_mm512_cvtps_epi32(n), _mm512_set1_epi32(127)), 23);
  return _mm512_mul_ps(p, _mm512_castsi512_ps(e));
}
__attribute__((target("avx512f"))) inline __m512 Load16(const float* p) {
  return _mm512_loadu_ps(p);
}
__attribute__((target("avx512f"))) inline __m512 Load16(const uint16_t* p) {
  const __m256i h = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p));
  return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(h), 16));
}
__attribute__((target("avx512f"))) inline __m512 Store16(float* p, __m512 x) {
  _mm512_storeu_ps(p, x);
  return x;
}
__attribute__((target("avx512f"))) inline __m512 Store16(uint16_t* p, __m512 x) {
  __m512i bits = _mm512_castps_si512(x);
  const __m512i lsb = _mm512_and_si512(_mm512_srli_epi32(bits, 16), _mm512_set1_epi32(1));
  bits = _mm512_add_epi32(bits, _mm512_add_epi32(lsb, _mm512_set1_epi32(0x7FFF)));
  const __m512i hi = _mm512_srli_epi32(bits, 16);
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), _mm512_cvtepi32_epi16(hi));
  return _mm512_castsi512_ps(_mm512_slli_epi32(hi, 16));
}

template <typename T>
__attribute__((target("avx512f"))) void ExpRowsAvx512(T* s, int64_t rows, int64_t cols,
                                                      float* sums) {
  for (int64_t i = 0; i < rows; ++i) {
    T* row = s + i * cols;
    __m512 vmax = _mm512_set1_ps(-std::numeric_limits<float>::infinity());
    int64_t j = 0;
    for (; j + 16 <= cols; j += 16) vmax = _mm512_max_ps(vmax, Load16(row + j));
    float m = _mm512_reduce_max_ps(vmax);
    for (; j < cols; ++j) m = std::max(m, ToFloat(row[j]));
    const __m512 vm = _mm512_set1_ps(m);
    __m512 vsum = _mm512_setzero_ps();
    for (j = 0; j + 16 <= cols; j += 16) {
      vsum = _mm512_add_ps(vsum,
                           Store16(row + j, ExpNonPositive16(_mm512_sub_ps(Load16(row + j), vm))));
    }
    float sum = _mm512_reduce_add_ps(vsum);
    for (; j < cols; ++j) sum += StoreFloat(row + j, ExpNonPositive(ToFloat(row[j]) - m));
    sums[i] = sum;
  }
}

#endif  // RCM_EXP_ROWS_X86

template <typename T>
void Dispatch(ExpRowsKernel kernel, T* s, int64_t rows, int64_t cols, float* sums) {
  if (kernel == ExpRowsKernel::kNone || kernel > BestExpRowsKernel()) {
    throw std::logic_error(
        std::string("ExpRows: the ") + ExpRowsKernelName(kernel) +
        " kernel does not run on this CPU (best: " + ExpRowsKernelName(BestExpRowsKernel()) + ")");
  }
#if RCM_EXP_ROWS_X86
  if (kernel == ExpRowsKernel::kAvx512) {
    ExpRowsAvx512(s, rows, cols, sums);
  } else {
    ExpRowsAvx2(s, rows, cols, sums);
  }
#else
  (void)s, (void)rows, (void)cols, (void)sums;
#endif
}

}  // namespace

ExpRowsKernel BestExpRowsKernel() {
#if RCM_EXP_ROWS_X86
  // __builtin_cpu_supports also checks that the OS saves the vector state.
  static const ExpRowsKernel best =
      __builtin_cpu_supports("avx512f")                                 ? ExpRowsKernel::kAvx512
      : __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") ? ExpRowsKernel::kAvx2
                                                                        : ExpRowsKernel::kNone;
  return best;
#else
  return ExpRowsKernel::kNone;
#endif
}

const char* ExpRowsKernelName(ExpRowsKernel kernel) {
  switch (kernel) {
    case ExpRowsKernel::kAvx2:
      return "avx2";
    case ExpRowsKernel::kAvx512:
      return "avx512";
    default:
      return "none";
  }
}

void ExpRows(float* s, int64_t rows, int64_t cols, float* sums) {
  Dispatch(BestExpRowsKernel(), s, rows, cols, sums);
}
void ExpRows(uint16_t* s_bf16, int64_t rows, int64_t cols, float* sums) {
  Dispatch(BestExpRowsKernel(), s_bf16, rows, cols, sums);
}
void ExpRows(ExpRowsKernel kernel, float* s, int64_t rows, int64_t cols, float* sums) {
  Dispatch(kernel, s, rows, cols, sums);
}
void ExpRows(ExpRowsKernel kernel, uint16_t* s_bf16, int64_t rows, int64_t cols, float* sums) {
  Dispatch(kernel, s_bf16, rows, cols, sums);
}

}  // namespace rcm
