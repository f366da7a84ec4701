#include "rcm/model/layers.h"

#include <gtest/gtest.h>

#include <cmath>

namespace rcm {
namespace {

double MaxAbsDiff(const torch::Tensor& a, const torch::Tensor& b) {
  return (a.to(torch::kDouble) - b.to(torch::kDouble)).abs().max().item<double>();
}

// softmax(q·kᵀ·scale)·v in double precision, the plain expression.
torch::Tensor PlainAttention(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                             double scale) {
  return torch::softmax(torch::matmul(q.to(torch::kDouble) * scale,
                                      k.to(torch::kDouble).transpose(-1, -2)),
                        -1)
      .matmul(v.to(torch::kDouble));
}

// The inference path (tasks of <= 128 query rows spread over two threads,
// in-place softmax) against the plain expression in double precision, under
// InferenceMode as the matcher runs it: worker threads must see that mode too.
TEST(BlockedAttentionTest, ThreadedBlocksEqualThePlainExpression) {
  const int saved = torch::get_num_threads();
  torch::set_num_threads(2);
  torch::manual_seed(0);
  const auto q = torch::randn({1, 4, 700, 64}), k = torch::randn({1, 4, 900, 64}),
             v = torch::randn({1, 4, 900, 64});
  const auto ref = PlainAttention(q, k, v, 1.0 / 8);
  {
    torch::InferenceMode guard;
    AttentionWorkspace ws;
    for (long block : {0L, 16L << 20, 900L * 50}) {  // one block per head; 128 rows; 50 rows
      const auto out = BlockedAttention(q, k, v, 1.0 / 8, block, &ws);
      EXPECT_EQ(out.sizes(), q.sizes());
      EXPECT_LT(MaxAbsDiff(out, ref), 1e-5) << "block " << block;
    }
    // A scale that is not a power of two is applied to the scores.
    const auto out = BlockedAttention(q, k, v, 0.1, 16L << 20, &ws);
    EXPECT_LT(MaxAbsDiff(out, PlainAttention(q, k, v, 0.1)), 1e-5);
    // Empty inputs give empty (or zero) outputs.
    EXPECT_EQ(BlockedAttention(q.narrow(2, 0, 0), k, v, 0.125, 0).size(2), 0);
  }
  torch::set_num_threads(saved);
}

// A workspace filled under InferenceMode (validation inside a training run)
// is then used under NoGrad and with autograd: its buffers are replaced, not
// written in place (which LibTorch refuses for inference tensors).
TEST(BlockedAttentionTest, WorkspaceFromInferenceModeServesTrainingAgain) {
  torch::manual_seed(1);
  const auto q = torch::randn({1, 4, 300, 64}), k = torch::randn({1, 4, 200, 64}),
             v = torch::randn({1, 4, 200, 64});
  AttentionWorkspace ws;
  torch::Tensor first;
  {
    torch::InferenceMode guard;
    first = BlockedAttention(q, k, v, 1.0 / 8, 16L << 20, &ws).clone();
  }
  {
    torch::NoGradGuard no_grad;
    EXPECT_LT(MaxAbsDiff(BlockedAttention(q, k, v, 1.0 / 8, 16L << 20, &ws), first), 1e-6);
  }
  const auto qg = q.clone().requires_grad_(true);
  const auto out = BlockedAttention(qg, k, v, 1.0 / 8, 16L << 20, &ws);
  out.sum().backward();
  EXPECT_TRUE(qg.grad().defined());
}

// With autograd: the blocked backward (recomputed probabilities, heads over
// threads) gives the gradients of the plain expression in double precision,
// for query counts that are not multiples of the block, a batch of two, and
// scales on either side of the product.
TEST(BlockedAttentionTest, GradientsEqualThePlainExpression) {
  const int saved = torch::get_num_threads();
  torch::set_num_threads(2);
  torch::manual_seed(1);
  for (double scale : {1.0 / 8, 0.3}) {
    for (long block : {0L, 16L << 20, 600L * 50}) {
      const auto q = torch::randn({2, 4, 300, 64}), k = torch::randn({2, 4, 600, 64}),
                 v = torch::randn({2, 4, 600, 64}), g = torch::randn({2, 4, 300, 64});
      const auto qg = q.clone().requires_grad_(true), kg = k.clone().requires_grad_(true),
                 vg = v.clone().requires_grad_(true);
      const auto out = BlockedAttention(qg, kg, vg, scale, block);
      out.backward(g);
      const auto qd = q.to(torch::kDouble).requires_grad_(true),
                 kd = k.to(torch::kDouble).requires_grad_(true),
                 vd = v.to(torch::kDouble).requires_grad_(true);
      const auto ref = torch::softmax(torch::matmul(qd * scale, kd.transpose(-1, -2)), -1).matmul(vd);
      ref.backward(g.to(torch::kDouble));
      EXPECT_LT(MaxAbsDiff(out, ref), 1e-5) << scale << " " << block;
      EXPECT_LT(MaxAbsDiff(qg.grad(), qd.grad()), 1e-4) << scale << " " << block;
      EXPECT_LT(MaxAbsDiff(kg.grad(), kd.grad()), 1e-4) << scale << " " << block;
      EXPECT_LT(MaxAbsDiff(vg.grad(), vd.grad()), 1e-4) << scale << " " << block;
    }
  }
  // Gradients reach inputs that are views of a larger tensor (as the heads are).
  const auto x = torch::randn({1, 200, 4, 64}).requires_grad_(true);
  const auto qkv = x.transpose(1, 2);
  BlockedAttention(qkv, qkv, qkv, 1.0 / 8, 16L << 20).sum().backward();
  EXPECT_EQ(x.grad().sizes(), x.sizes());
  EXPECT_TRUE(torch::isfinite(x.grad()).all().item<bool>());
  torch::set_num_threads(saved);
}

// BatchedMatmul equals torch::matmul, with gradients, for transposed views.
TEST(BatchedMatmulTest, EqualsMatmul) {
  torch::manual_seed(2);
  for (int64_t batch : {1, 4, 100}) {
    const auto a = torch::randn({batch, 64, 50}).requires_grad_(true);
    const auto b = torch::randn({batch, 70, 64}).requires_grad_(true);
    const auto ar = a.detach().clone().requires_grad_(true);
    const auto br = b.detach().clone().requires_grad_(true);
    const auto y = BatchedMatmul(a.transpose(1, 2), b.transpose(1, 2));
    const auto yr = torch::matmul(ar.transpose(1, 2), br.transpose(1, 2));
    EXPECT_EQ(y.sizes(), yr.sizes());
    EXPECT_LT(MaxAbsDiff(y, yr), 1e-4) << batch;
    const auto g = torch::randn(y.sizes());
    y.backward(g);
    yr.backward(g);
    EXPECT_LT(MaxAbsDiff(a.grad(), ar.grad()), 1e-4) << batch;
    EXPECT_LT(MaxAbsDiff(b.grad(), br.grad()), 1e-4) << batch;
  }
}

// The oneDNN route of LinearForward gives linear->forward's values and
// gradients, for inputs above and below its row threshold.
TEST(LinearForwardTest, EqualsTheModuleForward) {
  torch::manual_seed(0);
  torch::nn::Linear linear(256, 768);
  for (int64_t rows : {1, 255, 256, 3000}) {
    const auto x = torch::randn({1, rows, 256});
    const auto ref = linear->forward(x);
    {
      torch::InferenceMode guard;
      const auto y = LinearForward(*linear, x);
      EXPECT_EQ(y.sizes(), ref.sizes());
      EXPECT_LT(MaxAbsDiff(y, ref), 1e-4) << rows;
    }
    // With autograd: the same gradients for the input and the weights.
    const auto xg = x.clone().requires_grad_(true), xr = x.clone().requires_grad_(true);
    const auto g = torch::randn({1, rows, 768});
    linear->zero_grad();
    LinearForward(*linear, xg).backward(g);
    const auto dw = linear->weight.grad().clone(), db = linear->bias.grad().clone();
    linear->zero_grad();
    linear->forward(xr).backward(g);
    EXPECT_LT(MaxAbsDiff(xg.grad(), xr.grad()), 1e-4) << rows;
    EXPECT_LT(MaxAbsDiff(dw, linear->weight.grad()), 1e-3 * std::sqrt(rows)) << rows;
    EXPECT_LT(MaxAbsDiff(db, linear->bias.grad()), 1e-3 * std::sqrt(rows)) << rows;
  }
}

// bfloat16 attention (scores and probabilities rounded to bf16, the softmax
// in float32) stays within bf16 rounding of the double-precision expression,
// for key counts that are not multiples of the 8-wide kernel, and it did run
// in bf16 (it differs from the float32 result). With autograd it falls back
// to float32 (bf16 is for inference).
TEST(BlockedAttentionTest, BFloat16IsWithinItsRoundingOfFloat32) {
  const int saved = torch::get_num_threads();
  torch::set_num_threads(2);
  torch::manual_seed(3);
  for (int64_t nk : {900, 901, 5}) {
    const auto q = torch::randn({1, 4, 700, 64}), k = torch::randn({1, 4, nk, 64}),
               v = torch::randn({1, 4, nk, 64});
    const auto ref = PlainAttention(q, k, v, 1.0 / 8);
    torch::InferenceMode guard;
    AttentionWorkspace ws;
    const auto f32 = BlockedAttention(q, k, v, 1.0 / 8, 16L << 20, &ws);
    const auto bf16 = BlockedAttention(q, k, v, 1.0 / 8, 16L << 20, &ws, Precision::kBFloat16);
    EXPECT_EQ(bf16.scalar_type(), torch::kFloat);
    EXPECT_EQ(bf16.sizes(), q.sizes());
    const double scale = ref.abs().max().item<double>();
    EXPECT_LT(MaxAbsDiff(bf16, ref), 0.03 * scale) << nk;
    EXPECT_LT((bf16.to(torch::kDouble) - ref).abs().mean().item<double>(), 0.005 * scale) << nk;
    EXPECT_GT(MaxAbsDiff(bf16, f32), 1e-6) << nk;
    // The workspace, grown in bf16, serves float32 again.
    EXPECT_LT(MaxAbsDiff(BlockedAttention(q, k, v, 1.0 / 8, 16L << 20, &ws), f32), 1e-7) << nk;
  }
  const auto q = torch::randn({1, 4, 50, 64}).requires_grad_(true), k = torch::randn({1, 4, 60, 64});
  const auto out = BlockedAttention(q, k, k, 1.0 / 8, 16L << 20, nullptr, Precision::kBFloat16);
  const auto f32 = BlockedAttention(q, k, k, 1.0 / 8, 16L << 20, nullptr);
  EXPECT_LT(MaxAbsDiff(out, f32), 1e-7);
  out.sum().backward();
  EXPECT_TRUE(q.grad().defined());
  torch::set_num_threads(saved);
}

// LinearForward in bf16: within bf16 rounding of float32 above and below the
// oneDNN row threshold, with cached weight copies that follow an in-place
// update of the weights; with autograd it stays float32.
TEST(LinearForwardTest, BFloat16IsWithinItsRoundingAndFollowsWeightUpdates) {
  torch::manual_seed(4);
  torch::nn::Linear linear(256, 768);
  BFloat16Cache cache;
  for (int64_t rows : {1, 255, 256, 3000}) {
    const auto x = torch::randn({1, rows, 256});
    torch::Tensor ref, y;
    {
      torch::InferenceMode guard;
      ref = LinearForward(*linear, x);
      y = LinearForward(*linear, x, Precision::kBFloat16, &cache);
    }
    EXPECT_EQ(y.scalar_type(), torch::kFloat);
    EXPECT_EQ(y.sizes(), ref.sizes());
    const double scale = ref.abs().max().item<double>();
    EXPECT_LT(MaxAbsDiff(y, ref), 0.02 * scale) << rows;
    EXPECT_GT(MaxAbsDiff(y, ref), 0) << rows;
  }
  const auto x = torch::randn({300, 256});
  torch::Tensor before, after;
  {
    torch::InferenceMode guard;
    before = LinearForward(*linear, x, Precision::kBFloat16, &cache);
  }
  {
    torch::NoGradGuard no_grad;
    linear->weight.mul_(2);
    linear->bias.mul_(2);
  }
  {
    torch::InferenceMode guard;
    after = LinearForward(*linear, x, Precision::kBFloat16, &cache);
  }
  EXPECT_LT(MaxAbsDiff(after, 2 * before), 1e-5 * before.abs().max().item<double>() + 1e-6);
  const auto xg = x.clone().requires_grad_(true);
  const auto yg = LinearForward(*linear, xg, Precision::kBFloat16, &cache);
  EXPECT_LT(MaxAbsDiff(yg, linear->forward(x)), 1e-4);
  yg.sum().backward();
  EXPECT_TRUE(xg.grad().defined());
}

// Kept bf16 results (keep_bfloat16, bf16 inputs) carry the same values as
// the float32 path rounds to: a linear's kept result is its float32 result
// in bf16, a bf16 input gives what its float32 widening gives, and bf16 q, k,
// v give the bf16 attention's float32 output rounded. A product that does not
// run in bf16 takes a bf16 input in float32 and returns float32.
TEST(LinearForwardTest, KeptBFloat16ResultsHoldTheRoundedValues) {
  torch::manual_seed(5);
  torch::nn::Linear linear(256, 512);
  BFloat16Cache cache;
  torch::InferenceMode guard;
  for (int64_t rows : {100, 3000}) {  // torch::linear and oneDNN paths
    const auto x = torch::randn({1, rows, 256});
    const auto f32 = LinearForward(*linear, x, Precision::kBFloat16, &cache);
    const auto kept = LinearForward(*linear, x, Precision::kBFloat16, &cache, true);
    EXPECT_EQ(kept.scalar_type(), torch::kBFloat16);
    EXPECT_TRUE(torch::equal(kept, f32.to(torch::kBFloat16))) << rows;
    const auto xb = x.to(torch::kBFloat16);
    EXPECT_TRUE(
        torch::equal(LinearForward(*linear, xb, Precision::kBFloat16, &cache),
                     LinearForward(*linear, xb.to(torch::kFloat), Precision::kBFloat16, &cache)))
        << rows;
    const auto widened = LinearForward(*linear, xb, Precision::kFloat32, &cache, true);
    EXPECT_EQ(widened.scalar_type(), torch::kFloat);
    EXPECT_TRUE(torch::equal(widened, LinearForward(*linear, xb.to(torch::kFloat)))) << rows;
  }
  const auto q = torch::randn({1, 4, 300, 64}).to(torch::kBFloat16),
             k = torch::randn({1, 4, 500, 64}).to(torch::kBFloat16),
             v = torch::randn({1, 4, 500, 64}).to(torch::kBFloat16);
  auto widen = [](const torch::Tensor& t) { return t.to(torch::kFloat); };
  AttentionWorkspace ws;
  const auto from_f32 =
      BlockedAttention(widen(q), widen(k), widen(v), 1.0 / 8, 16L << 20, &ws, Precision::kBFloat16);
  const auto from_bf16 = BlockedAttention(q, k, v, 1.0 / 8, 16L << 20, &ws, Precision::kBFloat16);
  EXPECT_EQ(from_bf16.scalar_type(), torch::kBFloat16);
  EXPECT_TRUE(torch::equal(from_bf16, from_f32.to(torch::kBFloat16)));
  const auto f32 = BlockedAttention(q, k, v, 1.0 / 8, 16L << 20, &ws);
  EXPECT_EQ(f32.scalar_type(), torch::kFloat);
  EXPECT_TRUE(
      torch::equal(f32, BlockedAttention(widen(q), widen(k), widen(v), 1.0 / 8, 16L << 20, &ws)));
}

}  // namespace
}  // namespace rcm
