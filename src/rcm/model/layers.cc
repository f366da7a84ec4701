#include "rcm/model/layers.h"

#include <ATen/Parallel.h>
#include <ATen/ThreadLocalState.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "rcm/model/cpu_matmul.h"
#include "rcm/model/exp_rows.h"

namespace rcm {

namespace nn = torch::nn;

ChannelLayerNormImpl::ChannelLayerNormImpl(int64_t channels) {
  ln = register_module("ln", nn::LayerNorm(nn::LayerNormOptions({channels})));
}

namespace {

// LayerNorm in its weights' type: LibTorch 1.13's CPU kernel refuses a bf16
// input with float32 weights, which the trainer's autocast (whose lists leave
// layer_norm out) would otherwise hand it. A no-op in float32.
torch::Tensor LayerNormInWeightType(nn::LayerNormImpl& ln, const torch::Tensor& x) {
  const auto type = ln.weight.defined() ? ln.weight.scalar_type() : x.scalar_type();
  return ln.forward(x.scalar_type() == type ? x : x.to(type));
}

}  // namespace

torch::Tensor ChannelLayerNormImpl::forward(const torch::Tensor& x) {
  if (x.dim() == 3) return LayerNormInWeightType(*ln, x.transpose(1, 2)).transpose(1, 2);
  return LayerNormInWeightType(*ln, x.permute({0, 2, 3, 1})).permute({0, 3, 1, 2});
}

UpConvImpl::UpConvImpl(int64_t in_channels, int64_t out_channels) {
  up = register_module(
      "up", nn::Sequential(nn::Upsample(nn::UpsampleOptions()
                                            .scale_factor(std::vector<double>{2.0, 2.0})
                                            .mode(torch::kBilinear)
                                            .align_corners(false)),
                           Conv(in_channels, out_channels, 3), nn::BatchNorm2d(out_channels),
                           nn::ReLU()));
}

torch::Tensor UpConvImpl::forward(const torch::Tensor& x) { return up->forward(x); }

nn::Conv2d Conv(int64_t in, int64_t out, int64_t kernel, int64_t groups) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, kernel).padding(kernel / 2).groups(groups));
}

nn::Conv1d PointConv(int64_t in, int64_t out) { return nn::Conv1d(nn::Conv1dOptions(in, out, 1)); }

nn::Sequential FeedForward(int64_t in, int64_t out) {
  return nn::Sequential(nn::Linear(in, in), nn::LayerNorm(nn::LayerNormOptions({in})), nn::GELU(),
                        nn::Linear(in, out));
}

namespace {
// Whether a product on `x` with `weight` may run in bfloat16: asked for, on
// the CPU, on float32 values, with no gradient wanted.
bool UseBFloat16(Precision precision, const torch::Tensor& x, const torch::Tensor& weight) {
  return precision == Precision::kBFloat16 && x.device().is_cpu() &&
         (x.scalar_type() == torch::kFloat || x.scalar_type() == torch::kBFloat16) &&
         !(torch::GradMode::is_enabled() && (x.requires_grad() || weight.requires_grad()));
}
}  // namespace

torch::Tensor LinearForward(nn::LinearImpl& linear, const torch::Tensor& input, Precision precision,
                            BFloat16Cache* cache, bool keep_bfloat16) {
  constexpr int64_t kMinRows = 256;  // below this the convolution's set-up costs more
  const int64_t in = linear.weight.size(1), out = linear.weight.size(0);
  const bool shaped = input.dim() >= 1 && input.size(-1) == in;
  const bool bf16 = shaped && UseBFloat16(precision, input, linear.weight);
  // A kept bf16 result given to a product that does not run in bf16.
  const torch::Tensor x =
      !bf16 && input.scalar_type() == torch::kBFloat16 ? input.to(torch::kFloat) : input;
  const bool fast = shaped && x.device().is_cpu() && (x.scalar_type() == torch::kFloat || bf16) &&
                    linear.weight.scalar_type() == torch::kFloat && at::hasMKLDNN() &&
                    x.numel() / std::max<int64_t>(in, 1) >= kMinRows;
  if (!bf16 && !fast) return linear.forward(x);
  auto rows = x.reshape({-1, in});
  torch::Tensor w = linear.weight, b = linear.bias;
  if (bf16) {
    auto convert = [cache](const torch::Tensor& t) {
      if (!t.defined()) return t;
      return cache != nullptr ? cache->Get(t) : t.to(torch::kBFloat16);
    };
    rows = rows.to(torch::kBFloat16);
    w = convert(w);
    b = convert(b);
  }
  rows = rows.contiguous();
  const int64_t n = rows.size(0);
  std::vector<int64_t> shape(x.sizes().begin(), x.sizes().end());
  shape.back() = out;
  const auto result_type = bf16 && keep_bfloat16 ? torch::kBFloat16 : torch::kFloat;
  // Only bf16 reaches here with few rows (or without oneDNN).
  if (!fast) return torch::linear(rows, w, b).to(result_type).reshape(shape);
  // [n, in] row-major is the channels-last layout of an [1, in, n, 1] image.
  const auto image = rows.view({1, n, 1, in}).permute({0, 3, 1, 2});
  const auto y = torch::conv2d(image, w.view({out, in, 1, 1}), b);
  return y.permute({0, 2, 3, 1}).to(result_type).reshape(shape);
}

torch::Tensor FeedForwardForward(nn::SequentialImpl& ffn, const torch::Tensor& x,
                                 Precision precision, BFloat16Cache* cache, bool keep_bfloat16) {
  auto h = LinearForward(*ffn.ptr<nn::LinearImpl>(0), x, precision, cache);
  h = LayerNormInWeightType(*ffn.ptr<nn::LayerNormImpl>(1), h);
  h = ffn.ptr<nn::GELUImpl>(2)->forward(h);
  return LinearForward(*ffn.ptr<nn::LinearImpl>(3), h, precision, cache, keep_bfloat16);
}

AttentionSettings AttentionSettingsOf(const InferenceOptions& options) {
  AttentionSettings s;
  s.block_elements = options.attention_block_elements;
  s.linear_precision = options.attention_linear_precision;
  s.product_precision = options.attention_product_precision;
  return s;
}

torch::Tensor BatchedMatmul(const torch::Tensor& a, const torch::Tensor& b) {
  constexpr int64_t kMaxMatrices = 64;  // beyond this, per-call overheads dominate
  TORCH_CHECK(a.dim() >= 2 && a.dim() == b.dim(), "BatchedMatmul: operands of ", a.sizes(),
              " and ", b.sizes());
  const int64_t n = a.size(-2), m = b.size(-1);
  const int64_t count = a.numel() / std::max<int64_t>(1, n * a.size(-1));
  if (!a.device().is_cpu() || a.dim() == 2 || count > kMaxMatrices || count == 0) {
    return torch::matmul(a, b);
  }
  const auto a3 = a.reshape({count, n, a.size(-1)});
  const auto b3 = b.reshape({count, b.size(-2), m});
  std::vector<int64_t> shape(a.sizes().begin(), a.sizes().end());
  shape.back() = m;
  if (count == 1) return torch::mm(a3[0], b3[0]).view(shape);
  // unbind, not a3[i]: the backward of select builds a zero tensor of the
  // whole batch for each matrix, the backward of unbind one stack.
  const auto as = a3.unbind(0), bs = b3.unbind(0);
  std::vector<torch::Tensor> products;
  products.reserve(count);
  for (int64_t i = 0; i < count; ++i) products.push_back(torch::mm(as[i], bs[i]));
  return torch::stack(products).view(shape);
}

void AttentionWorkspace::Reserve(int threads) {
  if (static_cast<int>(scores.size()) < threads) scores.resize(threads);
}

torch::Tensor AttentionWorkspace::Buffer(int thread, int64_t rows, int64_t cols,
                                         const torch::TensorOptions& options) {
  torch::Tensor& t = scores.at(thread);
  const int64_t n = rows * cols;
  // A buffer made under InferenceMode cannot be written outside it (a model
  // validated with InferenceMode and then trained on, or run under NoGrad).
  if (!t.defined() || t.numel() < n || t.dtype() != options.dtype() ||
      t.device() != options.device() ||
      (t.is_inference() && !c10::InferenceMode::is_enabled())) {
    t = torch::empty({n}, options);
  }
  return t.narrow(0, 0, n).view({rows, cols});
}

namespace {

bool HaveExpRows() { return BestExpRowsKernel() != ExpRowsKernel::kNone; }

// Query rows per CPU task: on the 2-core reference machine 128-row tasks with
// single-threaded products run 25-30 % faster than whole-matrix products
// split over both threads (the score block stays in cache, and the softmax
// pass no longer goes to memory).
constexpr int64_t kTaskRows = 128;

// Rows of one score block: at most block_elements scores, and on the CPU at
// most kTaskRows rows.
int64_t BlockRows(int64_t nq, int64_t nk, long block_elements, bool cpu) {
  int64_t rows = nq;
  if (block_elements > 0) {
    rows = std::min(nq, std::max<int64_t>(1, block_elements / nk));
    if (cpu) rows = std::min(rows, kTaskRows);
  }
  return std::max<int64_t>(rows, 1);
}

// Whether score blocks for q can take the vector exp kernel (CPU floats).
bool UseFusedExp(const torch::Tensor& q) {
  return q.device().is_cpu() && HaveExpRows() && q.scalar_type() == torch::kFloat;
}

// s [n, nk] (contiguous) := softmax of its rows, in place.
void SoftmaxRowsInPlace(torch::Tensor& s, bool fused_exp) {
  if (fused_exp) {
    const int64_t n = s.size(0);
    std::vector<float> sums(n);
    ExpRows(s.data_ptr<float>(), n, s.size(1), sums.data());
    s.div_(torch::from_blob(sums.data(), {n, 1}));
  } else {
    // In place: the row softmax reads each element before writing it.
    at::_softmax_out(s, s, 1, false);
  }
}

// Runs fn(begin, end) over [0, n) on LibTorch's threads on the CPU (each
// worker under the caller's thread-local state: InferenceMode, grad mode),
// in the calling thread elsewhere.
template <typename Fn>
void ParallelTasks(bool cpu, int64_t n, const Fn& fn) {
  if (!cpu) {
    fn(0, n);
    return;
  }
  // Worker threads do not inherit the caller's InferenceMode or grad mode.
  const at::ThreadLocalState caller_state;
  at::parallel_for(0, n, 1, [&](int64_t begin, int64_t end) {
    at::ThreadLocalStateGuard state_guard(caller_state);
    fn(begin, end);
  });
}

// The blocks of one attention forward: heads x ceil(nq / rows) tasks of at
// most `rows` query rows, spread over LibTorch's threads on the CPU. Each
// thread's score buffer (`score_options`) is sized in the workspace before
// the parallel region (no allocation races); inside it block(s, h, start, n)
// computes the output rows [start, start + n) of head h from its score
// buffer s [n, nk], with single-threaded products.
template <typename Block>
void RunAttentionBlocks(bool cpu, int64_t heads, int64_t nq, int64_t nk, int64_t rows,
                        const torch::TensorOptions& score_options, AttentionWorkspace* workspace,
                        const Block& block) {
  const int64_t tasks_per_head = (nq + rows - 1) / rows;
  AttentionWorkspace local;
  AttentionWorkspace& ws = workspace != nullptr ? *workspace : local;
  const int threads = cpu ? at::get_num_threads() : 1;
  ws.Reserve(threads);
  for (int t = 0; t < threads; ++t) ws.Buffer(t, rows, nk, score_options);
  ParallelTasks(cpu, heads * tasks_per_head, [&](int64_t begin, int64_t end) {
    const int thread = cpu ? at::get_thread_num() : 0;
    for (int64_t task = begin; task < end; ++task) {
      const int64_t h = task / tasks_per_head, start = (task % tasks_per_head) * rows;
      const int64_t n = std::min(rows, nq - start);
      auto s = ws.Buffer(thread, n, nk, score_options);
      block(s, h, start, n);
    }
  });
}

// BlockedAttentionForward in bfloat16 (see BlockedAttention): the same
// blocks and tasks, with bf16 score buffers.
torch::Tensor BlockedAttentionForwardBf16(const torch::Tensor& q, const torch::Tensor& k,
                                          const torch::Tensor& v, double scale,
                                          long block_elements, AttentionWorkspace* workspace) {
  const int64_t nq = q.size(-2), nk = k.size(-2), d = q.size(-1), dv = v.size(-1);
  std::vector<int64_t> out_shape(q.sizes().begin(), q.sizes().end());
  out_shape.back() = dv;
  const auto bf16 = q.options().dtype(torch::kBFloat16);
  // The scale goes onto q before rounding (exact for a power of two, and so
  // on a bf16 q too).
  const auto q3 = (q * scale).reshape({-1, nq, d}).to(torch::kBFloat16).contiguous();
  const auto k3 = k.reshape({-1, nk, d}).to(torch::kBFloat16).contiguous();
  const auto v3 = v.reshape({-1, nk, dv}).to(torch::kBFloat16).contiguous();
  const int64_t heads = q3.size(0);
  auto out = torch::empty({heads, nq, dv}, q.options());
  const int64_t rows = BlockRows(nq, nk, block_elements, true);
  RunAttentionBlocks(true, heads, nq, nk, rows, bf16, workspace,
                     [&](torch::Tensor& s, int64_t h, int64_t start, int64_t n) {
                       std::vector<float> sums(n);
                       MatmulInto(s, q3[h].narrow(0, start, n), k3[h].t());
                       ExpRows(reinterpret_cast<uint16_t*>(s.data_ptr<at::BFloat16>()), n, nk,
                               sums.data());
                       auto ob = torch::empty({n, dv}, bf16);
                       MatmulInto(ob, s, v3[h]);
                       // The float32 quotient, rounded where the output is bf16.
                       out[h]
                           .narrow(0, start, n)
                           .copy_(ob.to(torch::kFloat).div_(torch::from_blob(sums.data(), {n, 1})));
                     });
  return out.view(out_shape);
}

torch::Tensor BlockedAttentionForward(const torch::Tensor& q, const torch::Tensor& k,
                                      const torch::Tensor& v, double scale, long block_elements,
                                      AttentionWorkspace* workspace) {
  const int64_t nq = q.size(-2), nk = k.size(-2), d = q.size(-1), dv = v.size(-1);
  std::vector<int64_t> out_shape(q.sizes().begin(), q.sizes().end());
  out_shape.back() = dv;
  // A power-of-two scale is exact on either side of the product, so it is
  // applied to q (small) rather than to the scores (large).
  int exponent = 0;
  const bool scale_q = std::frexp(scale, &exponent) == 0.5;
  const auto q3 = (scale_q ? q * scale : q).reshape({-1, nq, d}).contiguous();
  const auto k3 = k.reshape({-1, nk, d}).contiguous();
  const auto v3 = v.reshape({-1, nk, dv}).contiguous();
  const int64_t heads = q3.size(0);
  auto out = torch::empty({heads, nq, dv}, q.options());
  // (A GPU wants few large products instead: there the blocks are only capped.)
  const bool cpu = q.device().is_cpu();
  const int64_t rows = BlockRows(nq, nk, block_elements, cpu);
  const bool fused_exp = UseFusedExp(q);
  RunAttentionBlocks(cpu, heads, nq, nk, rows, q.options(), workspace,
                     [&](torch::Tensor& s, int64_t h, int64_t start, int64_t n) {
                       MatmulInto(s, q3[h].narrow(0, start, n), k3[h].t());
                       if (!scale_q) s.mul_(scale);
                       auto o = out[h].narrow(0, start, n);
                       if (fused_exp) {
                         std::vector<float> sums(n);
                         ExpRows(s.data_ptr<float>(), n, nk, sums.data());
                         MatmulInto(o, s, v3[h]);
                         o.div_(torch::from_blob(sums.data(), {n, 1}));
                       } else {
                         SoftmaxRowsInPlace(s, false);
                         MatmulInto(o, s, v3[h]);
                       }
                     });
  return out.view(out_shape);
}

// Attention with a memory-light backward pass (as in FlashAttention): the
// forward keeps only q, k, v and the output; the backward recomputes each
// block's probabilities P and forms, per head and query block,
//   dV += Pᵀ·dO,  dS = P ∘ (dO·Vᵀ − rowsum(dO ∘ O)),  dQ = dS·K·scale,
//   dK += dSᵀ·Q·scale,
// with the blocks in cache and the heads spread over the threads. Against
// LibTorch's autograd of softmax(q·kᵀ)·v this spares the score-sized
// tensors of every layer (kept for the backward, and stacked per head).
class AttentionFunction : public torch::autograd::Function<AttentionFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& q,
                               const torch::Tensor& k, const torch::Tensor& v, double scale,
                               int64_t block_elements) {
    const auto out = BlockedAttentionForward(q, k, v, scale, block_elements, nullptr);
    ctx->save_for_backward({q, k, v, out});
    ctx->saved_data["scale"] = scale;
    ctx->saved_data["block_elements"] = block_elements;
    return out;
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const double scale = ctx->saved_data["scale"].toDouble();
    const long block_elements = ctx->saved_data["block_elements"].toInt();
    const auto &q = saved[0], &k = saved[1], &v = saved[2], &out = saved[3];
    const int64_t nq = q.size(-2), nk = k.size(-2), d = q.size(-1), dv = v.size(-1);
    const auto q3 = q.reshape({-1, nq, d}).contiguous();
    const auto k3 = k.reshape({-1, nk, d}).contiguous();
    const auto v3 = v.reshape({-1, nk, dv}).contiguous();
    const auto o3 = out.reshape({-1, nq, dv}).contiguous();
    const auto do3 = grads[0].reshape({-1, nq, dv}).contiguous();
    const int64_t heads = q3.size(0);
    auto dq = torch::empty_like(q3), dk = torch::zeros_like(k3), dvv = torch::zeros_like(v3);
    const bool cpu = q.device().is_cpu();
    const bool fused_exp = UseFusedExp(q);
    const int64_t rows = BlockRows(nq, nk, block_elements, cpu);
    // One head per task: its dK and dV collect every query block.
    ParallelTasks(cpu, heads, [&](int64_t begin, int64_t end) {
      auto p = torch::empty({rows, nk}, q.options()), ds = torch::empty({rows, nk}, q.options());
      for (int64_t h = begin; h < end; ++h) {
        const auto kh = k3[h], vh = v3[h];
        auto dkh = dk[h], dvh = dvv[h];
        for (int64_t start = 0; start < nq; start += rows) {
          const int64_t n = std::min(rows, nq - start);
          const auto qb = q3[h].narrow(0, start, n), dob = do3[h].narrow(0, start, n);
          auto pb = p.narrow(0, 0, n), dsb = ds.narrow(0, 0, n);
          MatmulInto(pb, qb, kh.t());
          pb.mul_(scale);
          SoftmaxRowsInPlace(pb, fused_exp);
          dvh.addmm_(pb.t(), dob);
          MatmulInto(dsb, dob, vh.t());
          const auto rowdot = (dob * o3[h].narrow(0, start, n)).sum(1, true);
          dsb.sub_(rowdot).mul_(pb);
          auto dqb = dq[h].narrow(0, start, n);
          MatmulInto(dqb, dsb, kh);
          dqb.mul_(scale);
          dkh.addmm_(dsb.t(), qb, 1.0, scale);
        }
      }
    });
    return {dq.view(q.sizes()), dk.view(k.sizes()), dvv.view(v.sizes()), torch::Tensor(),
            torch::Tensor()};
  }
};

}  // namespace

torch::Tensor BlockedAttention(const torch::Tensor& q, const torch::Tensor& k,
                               const torch::Tensor& v, double scale, long block_elements,
                               AttentionWorkspace* workspace, Precision precision) {
  const int64_t nq = q.size(-2), nk = k.size(-2);
  if (nq == 0 || nk == 0) {
    std::vector<int64_t> out_shape(q.sizes().begin(), q.sizes().end());
    out_shape.back() = v.size(-1);
    return torch::zeros(out_shape, q.options());
  }
  if (torch::GradMode::is_enabled() &&
      (q.requires_grad() || k.requires_grad() || v.requires_grad())) {
    return AttentionFunction::apply(q, k, v, scale, static_cast<int64_t>(block_elements));
  }
  if (precision == Precision::kBFloat16 && q.device().is_cpu() && HaveExpRows() &&
      (q.scalar_type() == torch::kFloat || q.scalar_type() == torch::kBFloat16)) {
    return BlockedAttentionForwardBf16(q, k, v, scale, block_elements, workspace);
  }
  auto widen = [](const torch::Tensor& t) {
    return t.scalar_type() == torch::kBFloat16 ? t.to(torch::kFloat) : t;
  };
  return BlockedAttentionForward(widen(q), widen(k), widen(v), scale, block_elements, workspace);
}

}  // namespace rcm
