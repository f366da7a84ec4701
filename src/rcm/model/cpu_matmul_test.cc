#include "rcm/model/cpu_matmul.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdio>

namespace rcm {
namespace {

double MaxRelDiff(const torch::Tensor& a, const torch::Tensor& b) {
  const auto d = (a.to(torch::kDouble) - b.to(torch::kDouble)).abs().max().item<double>();
  return d / b.to(torch::kDouble).abs().max().item<double>();
}

// The attention's operand layouts: a query block times a transposed key
// matrix (a view), scores times values, into a row block of a larger output;
// float32 and bf16, and the shapes' tails (m = 1, 37).
TEST(MatmulIntoTest, EqualsTorchMmForTheAttentionLayouts) {
  torch::manual_seed(0);
  torch::InferenceMode guard;
  for (const auto type : {torch::kFloat, torch::kBFloat16}) {
    const double tolerance = type == torch::kFloat ? 1e-5 : 1e-2;
    for (const int64_t m : {1, 37, 128}) {
      const auto q = torch::randn({300, 64}).to(type), k = torch::randn({1724, 64}).to(type);
      const auto v = torch::randn({1724, 64}).to(type);
      auto s = torch::empty({m, 1724}, q.options());
      MatmulInto(s, q.narrow(0, 5, m), k.t());
      const auto s_ref = torch::mm(q.narrow(0, 5, m).to(torch::kFloat), k.t().to(torch::kFloat));
      EXPECT_LT(MaxRelDiff(s, s_ref), tolerance) << type << " m " << m;
      auto out = torch::zeros({200, 64}, q.options());
      auto rows = out.narrow(0, 10, m);
      MatmulInto(rows, s, v);
      EXPECT_LT(MaxRelDiff(rows, torch::mm(s.to(torch::kFloat), v.to(torch::kFloat))), tolerance)
          << type << " m " << m;
      EXPECT_EQ(out.narrow(0, 0, 10).abs().sum().item<double>(), 0);  // only its rows written
    }
  }
}

// A transposed left operand and a padded output row stride (the backward's
// layouts); strided operands oneDNN cannot read go to torch::mm_out.
TEST(MatmulIntoTest, OtherLayoutsAndTheFallback) {
  torch::manual_seed(1);
  const auto a = torch::randn({64, 50}), b = torch::randn({64, 70});
  auto wide = torch::empty({50, 100});
  auto c = wide.narrow(1, 0, 70);
  MatmulInto(c, a.t(), b);
  EXPECT_LT(MaxRelDiff(c, torch::mm(a.t(), b)), 1e-5);
  const auto strided = torch::randn({50, 128}).slice(1, 0, 128, 2);  // no unit stride
  auto d = torch::empty({50, 70});
  MatmulInto(d, strided, b);
  EXPECT_LT(MaxRelDiff(d, torch::mm(strided, b)), 1e-5);
  const auto as_double = torch::randn({8, 64}, torch::kDouble);
  auto e = torch::empty({8, 70}, torch::kDouble);
  MatmulInto(e, as_double, b.to(torch::kDouble));
  EXPECT_LT(MaxRelDiff(e, torch::mm(as_double, b.to(torch::kDouble))), 1e-12);
  std::printf("products on %s\n", HaveDirectMatmul() ? "oneDNN directly" : "torch::mm_out");
}

}  // namespace
}  // namespace rcm
