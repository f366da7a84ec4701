// Small building blocks shared by the model parts, under the authors'
// parameter names.
#pragma once

#include <torch/torch.h>

#include <vector>

#include "rcm/model/bfloat16.h"
#include "rcm/model/config.h"

namespace rcm {

// LayerNorm over the channel dimension (dim 1) of [B, C, N] or [B, C, H, W]
// tensors; the authors wrap nn.LayerNorm as `.ln`.
struct ChannelLayerNormImpl : torch::nn::Module {
  explicit ChannelLayerNormImpl(int64_t channels);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::LayerNorm ln{nullptr};
};
TORCH_MODULE(ChannelLayerNorm);

// Decoder step (spec §2): `up` = [0] bilinear ×2, [1] conv3×3, [2] BatchNorm, [3] ReLU.
struct UpConvImpl : torch::nn::Module {
  UpConvImpl(int64_t in_channels, int64_t out_channels);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::Sequential up{nullptr};
};
TORCH_MODULE(UpConv);

// Conv2d with the authors' padding convention (k/2).
torch::nn::Conv2d Conv(int64_t in, int64_t out, int64_t kernel, int64_t groups = 1);
// Per-point linear map over [B, C, N] (Conv1d, kernel 1).
torch::nn::Conv1d PointConv(int64_t in, int64_t out);
// The attention feed-forward: [0] Linear in→in, [1] LayerNorm, [2] GELU, [3] Linear in→out.
torch::nn::Sequential FeedForward(int64_t in, int64_t out);

// linear(x) for x [.., in]. On the CPU, for float inputs of at least 256 rows
// it runs as a 1×1 convolution in channels-last layout, i.e. on oneDNN's
// matrix kernels, which pick AVX-512 by themselves: on the reference machine
// (OpenBLAS pinned to its AVX2 kernels there) that is 2.1× the speed of
// torch::linear in inference (4800×256→768: 364 against 174 GFLOP/s) and
// 1.7× with the backward pass (2224×512→512), with the same values and
// gradients to float rounding. Otherwise it is linear->forward(x).
// kBFloat16 (CPU, no gradient wanted): the product runs in bfloat16 on
// oneDNN (weights from `cache`, converted once, or converted per call
// without one) and the result comes back as float32, or stays bf16 with
// `keep_bfloat16`, for a consumer that would round it to bf16 anyway (the
// same values, without two conversions). x may be bf16 itself (a kept
// result): a bf16 product reads it as it is, any other is given it in float32.
torch::Tensor LinearForward(torch::nn::LinearImpl& linear, const torch::Tensor& x,
                            Precision precision = Precision::kFloat32,
                            BFloat16Cache* cache = nullptr, bool keep_bfloat16 = false);
// A FeedForward sequence applied with LinearForward for its two linears (the
// LayerNorm and GELU between them stay float32); `keep_bfloat16` applies to
// the second.
torch::Tensor FeedForwardForward(torch::nn::SequentialImpl& ffn, const torch::Tensor& x,
                                 Precision precision = Precision::kFloat32,
                                 BFloat16Cache* cache = nullptr, bool keep_bfloat16 = false);

// a·b for a [.., n, k] and b [.., k, m] with the same leading dimensions,
// like torch::matmul. On the CPU it runs one torch::mm per matrix: LibTorch
// 1.13's CPU bmm is up to 10× slower than mm when there are several matrices
// and one operand is a transposed view (4 heads of 1024×64·64×1024: 55 ms
// against 4.4 ms here), and in training it is 5× slower with the backward
// pass. Autograd flows through the products. For many small matrices (the
// fine windows) a broadcast product and sum is faster than either.
torch::Tensor BatchedMatmul(const torch::Tensor& a, const torch::Tensor& b);

// Reusable scratch memory for attention scores. Fresh multi-megabyte
// allocations are expensive (every page faults on first touch), so one buffer
// per worker thread is kept and grown as needed; not shared between
// concurrent calls.
struct AttentionWorkspace {
  std::vector<torch::Tensor> scores;
  // bfloat16 copies of the layers' linear weights (bf16 linears).
  BFloat16Cache weights_bf16;
  // A [rows, cols] view of thread `thread`'s buffer, grown when too small.
  // Reserve(threads) must have been called first (outside parallel regions).
  torch::Tensor Buffer(int thread, int64_t rows, int64_t cols,
                       const torch::TensorOptions& options);
  void Reserve(int threads);
};

// softmax(q·kᵀ·scale)·v for q [.., Nq, d], k, v [.., Nk, d], exact (softmax
// rows are independent). It runs per head in query blocks whose scores hold
// at most `block_elements` floats (0: one block per head); under autograd the
// backward pass recomputes each block's probabilities instead of keeping the
// scores (as FlashAttention does), with the heads spread over the threads.
// On the CPU the blocks are also at most 128 rows, and they are spread over
// LibTorch's threads as independent tasks with single-threaded matrix
// products, so that each score block stays in cache. Keys and values are
// masked (zeroed) by the caller where needed. `workspace` may be null
// (temporary buffers are used). kBFloat16 (CPU with AVX2, no gradient
// wanted): q·kᵀ and softmax·v run in bfloat16 on oneDNN, and the softmax
// reads the bf16 scores and writes bf16 probabilities in one float32 pass
// (its row sums from the rounded probabilities, so each row still sums to 1).
// q, k and v may be bf16 (LinearForward's kept results); with bf16 products
// the output then is bf16 too (the float32 output rounded), else the inputs
// are taken in float32.
torch::Tensor BlockedAttention(const torch::Tensor& q, const torch::Tensor& k,
                               const torch::Tensor& v, double scale, long block_elements,
                               AttentionWorkspace* workspace = nullptr,
                               Precision precision = Precision::kFloat32);

// How the attention layers run (from InferenceOptions).
struct AttentionSettings {
  // Scores per block (InferenceOptions::attention_block_elements).
  long block_elements = InferenceOptions().attention_block_elements;
  // The linears' and the score/value products' precisions.
  Precision linear_precision = Precision::kFloat32;
  Precision product_precision = Precision::kFloat32;
};
AttentionSettings AttentionSettingsOf(const InferenceOptions& options);

}  // namespace rcm
