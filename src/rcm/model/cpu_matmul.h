// Single-threaded matrix products for the attention's CPU tasks, on oneDNN's
// kernels called directly. LibTorch 1.13 hands float32 products to the
// system BLAS (OpenBLAS, which a machine may pin to older kernels: here
// OPENBLAS_CORETYPE=Haswell gives 97 GFLOP/s per core on a 128×64·64×4800
// score block, oneDNN's AVX-512 kernel 210), and spends about 50 µs of its
// own per bf16 call (0.24 against 0.19 ms for that block); attention makes a
// few thousand such calls per pair.
#pragma once

#include <torch/types.h>

namespace rcm {

// Whether this build calls oneDNN directly (RCM_WITH_DNNL: Debian's
// libdnnl-dev, the library LibTorch itself runs on); without it, MatmulInto
// is torch::mm_out.
bool HaveDirectMatmul();

// c = a·b on the CPU in the calling thread (inside a parallel task, oneDNN
// runs serially), for a [m, k] and b [k, n] of one dtype, float32 or bf16,
// each with unit stride along one dimension (so transposed views such as
// k.t() are read in place), and c [m, n] of the same dtype with unit column
// stride, written in place. Anything else (other devices or dtypes, other
// layouts, autograd) goes to torch::mm_out. Primitives are created once per
// shape and layout, per thread, and kept in a small cache of this file's own
// (at most 64 per thread), whatever oneDNN's kernel cache is set to.
void MatmulInto(torch::Tensor& c, const torch::Tensor& a, const torch::Tensor& b);

}  // namespace rcm
