// rcm_precision_benchmark: what bfloat16 costs in matches and gains in time,
// part by part (issue 20). For each pair, RCM runs in float32 and then with
// each part in bf16 on its own (the extractor's convolutions, the attention's
// linears, its score and value products) and with all of them; it prints the
// time per pair and the share of the float32 matches each reproduces within
// 1 px (and 3 px) in both images.
//
//   rcm_precision_benchmark --weights W [--resize 640] [--threads 2] [--repeats 3]
//                           IMG0 IMG1 [IMG0 IMG1 ...]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <torch/torch.h>

#include "rcm/io/image.h"
#include "rcm/matching/match_agreement.h"
#include "rcm/matching/rcm_matcher.h"
#include "rcm/model/rcm_model.h"
#include "rcm/util/malloc_tuning.h"

namespace {

using Clock = std::chrono::steady_clock;

struct Config {
  const char* name;
  bool extractor, linears, products;
};

}  // namespace

int main(int argc, char** argv) {
  rcm::KeepFreedMemoryForReuse();
  CLI::App app{"RCM in float32 and bfloat16, part by part: time and reproduced matches"};
  std::string weights;
  std::vector<std::string> images;
  int resize = 640, threads = 2, repeats = 3;
  app.add_option("--weights", weights, "RCM weights (safetensors)")->required();
  app.add_option("--resize", resize, "long side in pixels (0: as given)");
  app.add_option("--threads", threads, "intra-op threads");
  app.add_option("--repeats", repeats, "timed runs per configuration (median reported)");
  app.add_option("images", images, "image pairs: IMG0 IMG1 [IMG0 IMG1 ...]")->required();
  CLI11_PARSE(app, argc, argv);
  try {
    if (images.size() % 2 != 0) throw std::runtime_error("images come in pairs");
    torch::set_num_threads(threads);
    auto model = rcm::LoadRcmModel(weights);
    const int stride = model->config.size_multiple();
    const std::vector<Config> configs = {{"fp32", false, false, false},
                                         {"bf16 extractor", true, false, false},
                                         {"bf16 linears", false, true, false},
                                         {"bf16 products", false, false, true},
                                         {"bf16 linears+products", false, true, true},
                                         {"bf16 all", true, true, true}};
    std::vector<double> total_time(configs.size()), total_share1(configs.size()),
        total_share3(configs.size());
    const int pairs = static_cast<int>(images.size() / 2);
    for (int p = 0; p < pairs; ++p) {
      const auto a = rcm::PrepareImage(rcm::ReadGrayImage(images[2 * p]), stride, resize,
                                       torch::kCPU);
      const auto b = rcm::PrepareImage(rcm::ReadGrayImage(images[2 * p + 1]), stride, resize,
                                       torch::kCPU);
      rcm::Matches ref;
      for (size_t c = 0; c < configs.size(); ++c) {
        rcm::InferenceOptions o;
        auto pick = [](bool bf16) {
          return bf16 ? rcm::Precision::kBFloat16 : rcm::Precision::kFloat32;
        };
        o.extractor_precision = pick(configs[c].extractor);
        o.attention_linear_precision = pick(configs[c].linears);
        o.attention_product_precision = pick(configs[c].products);
        torch::InferenceMode guard;
        auto run = [&] {
          return model->MatchPair(a.tensor, b.tensor, o, {a.valid_height, a.valid_width},
                                  {b.valid_height, b.valid_width});
        };
        auto out = run();  // warm-up (and the bf16 weight copies)
        std::vector<double> times;
        for (int r = 0; r < repeats; ++r) {
          const auto t0 = Clock::now();
          out = run();
          times.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
        }
        std::sort(times.begin(), times.end());
        rcm::Matches m;
        m.points0 = rcm::ToCallerPoints(out.mkpts0_f, a);
        m.points1 = rcm::ToCallerPoints(out.mkpts1_f, b);
        if (c == 0) ref = m;
        const double s1 = rcm::SharedMatchShare(ref, m, 1.0), s3 = rcm::SharedMatchShare(ref, m, 3.0);
        total_time[c] += times[times.size() / 2];
        total_share1[c] += s1;
        total_share3[c] += s3;
        std::printf("pair %d  %-22s %6.3f s/pair  %5zu matches  %5.1f %% of fp32 within 1 px, "
                    "%5.1f %% within 3 px\n",
                    p + 1, configs[c].name, times[times.size() / 2], m.size(), 100 * s1,
                    100 * s3);
        std::fflush(stdout);
      }
    }
    std::printf("\nmean over %d pairs (%s, long side %d, %d threads):\n", pairs,
                rcm::VariantName(model->config.variant).c_str(), resize, threads);
    for (size_t c = 0; c < configs.size(); ++c) {
      std::printf("  %-22s %6.3f s/pair  %5.1f %% within 1 px  %5.1f %% within 3 px\n",
                  configs[c].name, total_time[c] / pairs, 100 * total_share1[c] / pairs,
                  100 * total_share3[c] / pairs);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
