// rcm_stage_benchmark: wall time of each stage of RCM inference on one pair
// (extraction, switcher, branches, attention, assignment, fine), to see where
// a pair's time goes.
//
//   rcm_stage_benchmark --weights W [--size 640x480] [--threads 2] [--repeats 3]
//                       [--precision fp32|bf16] [--extractor P] [--linears P] [--products P]
//                       [--image0 A --image1 B]   (built with OpenCV; default: synthetic)
#include <chrono>
#include <cstdio>
#include <map>

#include <CLI/CLI.hpp>
#include <torch/torch.h>

#include "rcm/util/malloc_tuning.h"

#include "rcm/model/rcm_model.h"
#ifdef RCM_STAGE_BENCHMARK_IMAGES
#include <opencv2/imgproc.hpp>

#include "rcm/io/image.h"
#include "rcm/matching/rcm_matcher.h"
#endif

namespace {
using Clock = std::chrono::steady_clock;

// The benchmark's pair [2,1,h,w] in [0,1]: the given images resized to the
// size (as rcm_match_benchmark does) and converted as the matcher converts
// them (PrepareImage; padded to a multiple of `stride`), or smooth random texture, which gives
// plenty of keypoints for any weights.
torch::Tensor BenchmarkPair(int w, int h, int stride, const std::string& image0,
                            const std::string& image1) {
  if (image0.empty() != image1.empty()) throw std::runtime_error("give both --image0 and --image1");
  if (image0.empty()) {
    auto img = torch::rand({2, 1, h / 4, w / 4});
    return torch::nn::functional::interpolate(img, torch::nn::functional::InterpolateFuncOptions()
                                                       .size(std::vector<int64_t>{h, w})
                                                       .mode(torch::kBilinear)
                                                       .align_corners(false));
  }
#ifdef RCM_STAGE_BENCHMARK_IMAGES
  std::vector<torch::Tensor> images;
  for (const auto& path : {image0, image1}) {
    cv::Mat gray;
    cv::resize(rcm::ReadGrayImage(path), gray, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    images.push_back(rcm::PrepareImage(gray, stride, 0, torch::kCPU).tensor);  // as the matcher
  }
  return torch::cat(images, 0);
#else
  (void)stride;
  throw std::runtime_error("this build has no OpenCV: --image0/--image1 are not available");
#endif
}
}  // namespace

int main(int argc, char** argv) {
  rcm::KeepFreedMemoryForReuse();
  CLI::App app{"Per-stage timing of RCM inference"};
  std::string weights, size = "640x480";
  int threads = 2, repeats = 3;
  long block = rcm::InferenceOptions().attention_block_elements;
  app.add_option("--weights", weights, "weights (safetensors)")->required();
  app.add_option("--size", size, "WxH");
  app.add_option("--threads", threads, "intra-op threads");
  app.add_option("--repeats", repeats, "runs (the last is reported)");
  app.add_option("--block-elements", block, "attention block size in scores (0: unblocked)");
  std::string precision = "fp32", extractor, linears, products, image0, image1;
  app.add_option("--image0", image0, "first image, resized to --size (default: synthetic)");
  app.add_option("--image1", image1, "second image");
  app.add_option("--precision", precision, "fp32 or bf16: every part (InferenceOptions::SetPrecision)");
  app.add_option("--extractor", extractor, "fp32 or bf16: the extractor's (overrides --precision)");
  app.add_option("--linears", linears, "fp32 or bf16: the attention linears'");
  app.add_option("--products", products, "fp32 or bf16: the attention score/value products'");
  CLI11_PARSE(app, argc, argv);
  int w = 0, h = 0;
  if (std::sscanf(size.c_str(), "%dx%d", &w, &h) != 2) return 2;
  try {
    torch::set_num_threads(threads);
    torch::manual_seed(0);
    auto model = rcm::LoadRcmModel(weights);
    torch::InferenceMode guard;
    rcm::InferenceOptions options;
    options.attention_block_elements = block;
    options.SetPrecision(rcm::ParsePrecision(precision));
    if (!extractor.empty()) options.extractor_precision = rcm::ParsePrecision(extractor);
    if (!linears.empty()) options.attention_linear_precision = rcm::ParsePrecision(linears);
    if (!products.empty()) options.attention_product_precision = rcm::ParsePrecision(products);
    const auto img = BenchmarkPair(w, h, model->config.size_multiple(), image0, image1);
    std::map<std::string, double> t;
    for (int r = 0; r < repeats; ++r) {
      t.clear();
      auto tick = Clock::now();
      auto lap = [&](const char* name) {
        const auto now = Clock::now();
        t[name] += std::chrono::duration<double>(now - tick).count();
        tick = now;
      };
      const auto src = model->Extract(img.narrow(0, 0, 1), options);
      const auto tgt = model->Extract(img.narrow(0, 1, 1), options);
      lap("1 extractor (both images)");
      const auto p = model->extractor->EstimateScale(src.cDa, tgt.cDa);
      lap("2 switcher");
      const auto kp = rcm::SelectKeypoints(src.scores[0], h, w, options);
      const auto d0 = model->extractor->SparseDescriptors(src, kp.xy);
      const auto d1 = model->extractor->DenseDescriptors(tgt);
      const int64_t c = model->config.coarse_stride();
      const int64_t hc = h / c, wc = w / c;
      const auto yy = torch::arange(hc).mul(c).view({-1, 1}).expand({hc, wc}).reshape({-1});
      const auto xx = torch::arange(wc).mul(c).view({1, -1}).expand({hc, wc}).reshape({-1});
      const auto grid = torch::stack({xx, yy}, 1).to(torch::kFloat);
      const auto gs = tgt.scores[0].index({yy, xx});
      lap("3 keypoints + branches");
      torch::Tensor a, b;
      std::tie(a, b) = model->Attend(d0, kp.xy, kp.scores, {h, w}, d1, grid, gs, {h, w},
                                     torch::Tensor(), options);
      lap("4 attention (5 layers)");
      const auto P = model->assign(a, b, model->dustbin, torch::Tensor());
      const auto s = rcm::SummarizeAssignment(P);
      auto i_ids = torch::nonzero(s.best_p[0] > options.match_threshold).select(1, 0);
      if (i_ids.size(0) == 0) i_ids = torch::arange(std::min<int64_t>(kp.xy.size(0), 500));
      const auto j_ids = s.best_j[0].index({i_ids});
      lap("5 assignment");
      model->Refine(src.feat_f, tgt.feat_f, a, b, kp.xy, i_ids, j_ids, wc);
      lap("6 fine");
      if (r == repeats - 1) {
        std::printf("%s %dx%d, extractor %s, linears %s, products %s, %d threads, %lld keypoints, %lld grid cells, %lld matches\n",
                    rcm::VariantName(model->config.variant).c_str(), w, h,
                    rcm::PrecisionName(options.extractor_precision).c_str(),
                    rcm::PrecisionName(options.attention_linear_precision).c_str(),
                    rcm::PrecisionName(options.attention_product_precision).c_str(), threads,
                    static_cast<long long>(kp.xy.size(0)), static_cast<long long>(hc * wc),
                    static_cast<long long>(i_ids.size(0)));
      }
    }
    double total = 0;
    for (const auto& kv : t) {
      std::printf("  %-28s %8.3f s\n", kv.first.c_str(), kv.second);
      total += kv.second;
    }
    std::printf("  %-28s %8.3f s\n", "total", total);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
