#include "rcm/model/cpu_matmul.h"

#include <ATen/ops/mm.h>
#include <c10/core/GradMode.h>

#if defined(RCM_WITH_DNNL)
#include <array>
#include <oneapi/dnnl/dnnl.hpp>
#include <unordered_map>
#endif

namespace rcm {

#if defined(RCM_WITH_DNNL)
namespace {

// Sizes, strides and type of one product; the key of its primitive.
struct Shape {
  std::array<int64_t, 9> v;  // m, k, n, a strides (2), b strides (2), c row stride, dtype
  bool operator==(const Shape& o) const { return v == o.v; }
};
struct ShapeHash {
  size_t operator()(const Shape& s) const {
    size_t h = 1469598103934665603ull;
    for (int64_t x : s.v) h = (h ^ static_cast<size_t>(x)) * 1099511628211ull;
    return h;
  }
};

struct Primitive {
  bool supported = false;  // oneDNN refused the layout: torch::mm_out
  dnnl::matmul matmul;
  dnnl::memory::desc a, b, c;
};

dnnl::engine& Engine() {
  static dnnl::engine engine(dnnl::engine::kind::cpu, 0);
  return engine;
}

// One cache and stream per thread: no locks on the tasks' path. A pair needs
// about 16 shapes (4 query/key count combinations, a full query block and a
// tail each, 2 products; training's backward adds its own), and they change
// with every pair's keypoint count, so the cache is small and emptied when
// full. It is this file's own: a program that turns oneDNN's kernel cache off
// (SetKernelCacheCapacity(0), kernel_cache.h) to keep its memory flat must
// not compile a kernel for each of the thousands of products of a pair.
constexpr size_t kMaxPrimitives = 64;
struct ThreadState {
  dnnl::stream stream{Engine()};
  std::unordered_map<Shape, Primitive, ShapeHash> primitives;
};
ThreadState& State() {
  thread_local ThreadState state;
  return state;
}

bool UnitStrideOneWay(const torch::Tensor& t) { return t.stride(0) == 1 || t.stride(1) == 1; }

}  // namespace

bool HaveDirectMatmul() { return true; }

void MatmulInto(torch::Tensor& c, const torch::Tensor& a, const torch::Tensor& b) {
  const auto type = a.scalar_type();
  const bool direct = a.device().is_cpu() && a.dim() == 2 && b.dim() == 2 && c.dim() == 2 &&
                      (type == torch::kFloat || type == torch::kBFloat16) &&
                      b.scalar_type() == type && c.scalar_type() == type && b.device().is_cpu() &&
                      c.device().is_cpu() && a.size(1) == b.size(0) && c.size(0) == a.size(0) &&
                      c.size(1) == b.size(1) && a.numel() > 0 && b.numel() > 0 &&
                      UnitStrideOneWay(a) && UnitStrideOneWay(b) && c.stride(1) == 1 &&
                      c.stride(0) >= c.size(1) &&
                      !(c10::GradMode::is_enabled() && (a.requires_grad() || b.requires_grad()));
  if (!direct) {
    at::mm_out(c, a, b);
    return;
  }
  const int64_t m = a.size(0), k = a.size(1), n = b.size(1);
  const Shape shape{{m, k, n, a.stride(0), a.stride(1), b.stride(0), b.stride(1), c.stride(0),
                     static_cast<int64_t>(type)}};
  ThreadState& state = State();
  auto it = state.primitives.find(shape);
  if (it == state.primitives.end()) {
    if (state.primitives.size() >= kMaxPrimitives) state.primitives.clear();
    const auto dt =
        type == torch::kFloat ? dnnl::memory::data_type::f32 : dnnl::memory::data_type::bf16;
    Primitive p;
    try {
      p.a = dnnl::memory::desc({m, k}, dt, {a.stride(0), a.stride(1)});
      p.b = dnnl::memory::desc({k, n}, dt, {b.stride(0), b.stride(1)});
      p.c = dnnl::memory::desc({m, n}, dt, {c.stride(0), 1});
      p.matmul =
          dnnl::matmul(dnnl::matmul::primitive_desc(dnnl::matmul::desc(p.a, p.b, p.c), Engine()));
      p.supported = true;
    } catch (const dnnl::error&) {
      p.supported = false;
    }
    it = state.primitives.emplace(shape, std::move(p)).first;
  }
  const Primitive& p = it->second;
  if (!p.supported) {
    at::mm_out(c, a, b);
    return;
  }
  // oneDNN only reads a and b; its memory objects take non-const pointers.
  dnnl::memory am(p.a, Engine(), const_cast<void*>(a.data_ptr()));
  dnnl::memory bm(p.b, Engine(), const_cast<void*>(b.data_ptr()));
  dnnl::memory cm(p.c, Engine(), c.data_ptr());
  p.matmul.execute(state.stream, {{DNNL_ARG_SRC, am}, {DNNL_ARG_WEIGHTS, bm}, {DNNL_ARG_DST, cm}});
  state.stream.wait();
}

#else  // !RCM_WITH_DNNL

bool HaveDirectMatmul() { return false; }

void MatmulInto(torch::Tensor& c, const torch::Tensor& a, const torch::Tensor& b) {
  at::mm_out(c, a, b);
}

#endif

}  // namespace rcm
