// rcm_match_benchmark: time per pair, peak memory and achieved GFLOP/s of RCM
// inference on CPU in float32 and bfloat16, next to this machine's
// matrix-product peak measured in the same run, and the share of the float32
// matches that bf16 reproduces within 1 px. Each size and precision runs in a
// fresh process so that its peak RSS is its own. With --rcm, also the whole
// `rcm match` process for one pair at each size (start-up included).
//
//   rcm_match_benchmark --weights W [--sizes 640x480,1216x912] [--threads 2]
//                       [--repeats 3] [--precisions fp32,bf16] [--image0 A --image1 B]
//                       [--rcm build/tools/rcm]
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <vector>

#include <CLI/CLI.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <torch/torch.h>

#include "rcm/util/malloc_tuning.h"

#include "rcm/io/image.h"
#include "rcm/matching/match_agreement.h"
#include "rcm/matching/rcm_matcher.h"
#include "rcm/model/rcm_model.h"

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

double PeakRssMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // Linux reports KiB
}

// Best single-precision matrix product rate (GFLOP/s) over a few runs.
double MatmulPeakGflops() {
  const int64_t n = 2048;
  const auto a = torch::randn({n, n}), b = torch::randn({n, n});
  auto c = torch::mm(a, b);  // warm-up
  double best = 1e30;
  for (int i = 0; i < 5; ++i) {
    const auto t0 = Clock::now();
    c = torch::mm(a, b);
    best = std::min(best, Seconds(t0, Clock::now()));
  }
  return 2.0 * n * n * n / best / 1e9;
}

// Multiply-add count ×2 of the network for one pair of H×W images with n
// source keypoints and m coarse matches (the convolutions, projections and
// attention products; element-wise work is left out).
double ModelFlops(const rcm::ModelConfig& cfg, double h, double w, double n, double m) {
  const double hw = h * w;
  auto conv = [](double cin, double cout, double k, double pixels) {
    return 2 * cin * cout * k * k * pixels;
  };
  double img = conv(1, 64, 3, hw) + conv(64, 64, 3, hw) + 2 * conv(64, 64, 3, hw / 4) +
               conv(64, 128, 3, hw / 16) + conv(128, 128, 3, hw / 16) +
               2 * conv(128, 128, 3, hw / 64) + conv(128, 256, 3, hw / 64) +
               conv(256, 65, 1, hw / 64) + conv(128, 256, 3, hw / 64) + conv(256, 256, 1, hw / 64);
  if (cfg.lite()) {
    img += 2 * conv(256, 256, 3, hw / 256) + conv(256, 128, 3, hw / 64) +
           conv(256, 128, 3, hw / 64) + conv(128, 128, 3, hw / 64) + conv(128, 128, 3, hw / 16);
  } else {
    img += conv(256, 128, 3, hw / 16);
  }
  img += conv(256, 128, 3, hw / 16) + conv(128, 128, 3, hw / 16) + conv(128, 64, 3, hw / 4) +
         conv(128, 64, 3, hw / 4) + conv(64, 64, 3, hw / 4);
  img += conv(256, 64, 3, hw / 64) + conv(64, 64, 3, hw / 64);  // switcher branch
  const double c = cfg.coarse_stride();
  const double grid = hw / (c * c);
  const double d = 256;
  auto self = [&](double t) {
    return 2 * t * d * 3 * d + 4 * t * t * d + 2 * t * d * d + 2 * t * (2 * d * 2 * d + 2 * d * d);
  };
  auto cross = [&](double a, double b) {
    return 2 * (a + b) * d * d * 3 + 8 * a * b * d + 2 * (a + b) * (2 * d * 2 * d + 2 * d * d);
  };
  const double attention = 5 * (self(n) + self(grid) + cross(n, grid));
  const double assign = 2 * (n + grid) * d * d + 2 * n * grid * d;
  const double ww = cfg.fine_window() * cfg.fine_window();
  const double fine = m * ww * (2 * 128 * 64 * 2 + 2 * 64 * 64 * 9) * 2;
  return 2 * img + 2 * n * d * 448 + 2 * grid * d * 448 + attention + assign + fine;
}

// The benchmark's pair at one size: the given images resized, or a synthetic
// pair (blurred noise and a rotated, scaled copy).
std::pair<cv::Mat, cv::Mat> BenchmarkPair(int width, int height, const std::string& image0,
                                          const std::string& image1) {
  cv::Mat a, b;
  if (!image0.empty()) {
    cv::resize(rcm::ReadGrayImage(image0), a, cv::Size(width, height), 0, 0, cv::INTER_AREA);
    cv::resize(rcm::ReadGrayImage(image1), b, cv::Size(width, height), 0, 0, cv::INTER_AREA);
  } else {
    a.create(height, width, CV_8UC1);
    cv::randu(a, 0, 255);
    cv::GaussianBlur(a, a, cv::Size(0, 0), 2.0);
    cv::warpAffine(a, b, cv::getRotationMatrix2D({width / 2.f, height / 2.f}, 10, 1.1), a.size());
  }
  return {a, b};
}

// Matches as text, one "x0 y0 x1 y1" per line (passed between the processes).
void WriteMatchesText(const rcm::Matches& m, const std::string& path) {
  std::ofstream out(path);
  out.precision(9);
  for (size_t i = 0; i < m.size(); ++i) {
    out << m.points0[i].x << ' ' << m.points0[i].y << ' ' << m.points1[i].x << ' '
        << m.points1[i].y << '\n';
  }
}

rcm::Matches ReadMatchesText(const std::string& path) {
  std::ifstream in(path);
  rcm::Matches out;
  rcm::Point2f a, b;
  while (in >> a.x >> a.y >> b.x >> b.y) {
    out.points0.push_back(a);
    out.points1.push_back(b);
  }
  return out;
}

int RunOne(const std::string& weights, int width, int height, int repeats, int max_keypoints,
           const std::string& image0, const std::string& image1, rcm::Precision precision,
           const std::string& matches_out) {
  const auto model = rcm::LoadRcmModel(weights);
  rcm::MatcherOptions options;
  options.method = model->config.lite() ? rcm::MatcherMethod::kRcmLite : rcm::MatcherMethod::kRcm;
  options.weights = weights;
  options.max_keypoints = max_keypoints;
  options.precision = precision;
  auto matcher = rcm::CreateRcmMatcher(options);
  const auto [a, b] = BenchmarkPair(width, height, image0, image1);
  rcm::Matches m = matcher->Match(a, b);  // warm-up
  std::vector<double> times;
  for (int i = 0; i < repeats; ++i) {
    const auto t0 = Clock::now();
    m = matcher->Match(a, b);
    times.push_back(Seconds(t0, Clock::now()));
  }
  std::sort(times.begin(), times.end());
  const double t = times[times.size() / 2];
  const double flops = ModelFlops(model->config, height, width, m.source_keypoints.size(), m.size());
  const double peak = MatmulPeakGflops();
  if (!matches_out.empty()) WriteMatchesText(m, matches_out);
  std::printf("%-8s %-4s %5dx%-5d threads %d  keypoints %5zu  matches %5zu  time/pair %7.3f s  "
              "(min %.3f)  peak RSS %7.0f MiB  model %6.1f GFLOP  achieved %6.1f GFLOP/s  "
              "matmul peak %6.1f GFLOP/s\n",
              rcm::VariantName(model->config.variant).c_str(),
              rcm::PrecisionName(precision).c_str(), width, height,
              torch::get_num_threads(), m.source_keypoints.size(), m.size(), t, times.front(),
              PeakRssMiB(), flops / 1e9, flops / t / 1e9, peak);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  rcm::KeepFreedMemoryForReuse();
  CLI::App app{"RCM inference benchmark (time per pair, peak memory, GFLOP/s)"};
  std::string weights, sizes = "640x480,1216x912", image0, image1, single, precisions = "fp32,bf16",
              single_precision = "fp32", matches_out, rcm_tool;
  int threads = 2, repeats = 3, max_keypoints = 2048;
  app.add_option("--weights", weights, "weights (safetensors)")->required();
  app.add_option("--sizes", sizes, "comma-separated WxH list");
  app.add_option("--threads", threads, "intra-op threads");
  app.add_option("--repeats", repeats, "timed runs per size (median reported)");
  app.add_option("--max-keypoints", max_keypoints, "source keypoints kept");
  app.add_option("--image0", image0, "first image (resized to each size; default: synthetic)");
  app.add_option("--image1", image1, "second image");
  app.add_option("--precisions", precisions, "comma-separated: fp32, bf16");
  app.add_option("--rcm", rcm_tool,
                 "the rcm executable: also time a whole `rcm match` process per size and precision");
  app.add_option("--single", single, "internal: run one size in this process");
  app.add_option("--single-precision", single_precision, "internal: its precision");
  app.add_option("--matches-out", matches_out, "internal: write its matches here");
  CLI11_PARSE(app, argc, argv);
  try {
    torch::set_num_threads(threads);
    if (!single.empty()) {
      int w = 0, h = 0;
      if (std::sscanf(single.c_str(), "%dx%d", &w, &h) != 2) throw std::runtime_error("bad size");
      return RunOne(weights, w, h, repeats, max_keypoints, image0, image1,
                    rcm::ParsePrecision(single_precision), matches_out);
    }
    auto split = [](const std::string& list) {
      std::vector<std::string> items;
      std::stringstream ss(list);
      std::string item;
      while (std::getline(ss, item, ',')) items.push_back(item);
      return items;
    };
    const auto precision_list = split(precisions);
    for (const auto& p : precision_list) rcm::ParsePrecision(p);  // fail before running
    const auto tmp = std::filesystem::temp_directory_path() /
                     ("rcm_match_benchmark_" + std::to_string(::getpid()));
    std::filesystem::create_directories(tmp);
    // rcm match refuses weights of the other variant: name the method (read once).
    const char* method =
        rcm_tool.empty() ? "" : (rcm::LoadRcmModel(weights)->config.lite() ? "rcm-lite" : "rcm");
    int status = 0;
    for (const auto& size : split(sizes)) {
      int w = 0, h = 0;
      if (std::sscanf(size.c_str(), "%dx%d", &w, &h) != 2) throw std::runtime_error("bad size " + size);
      std::vector<std::string> files;
      for (const auto& p : precision_list) {
        const std::string out = (tmp / (size + "_" + p + ".txt")).string();
        std::ostringstream cmd;
        cmd << "'" << argv[0] << "' --single " << size << " --single-precision " << p
            << " --matches-out '" << out << "' --weights '" << weights << "' --threads " << threads
            << " --repeats " << repeats << " --max-keypoints " << max_keypoints;
        if (!image0.empty()) cmd << " --image0 '" << image0 << "' --image1 '" << image1 << "'";
        std::cout.flush();
        status |= std::system(cmd.str().c_str());
        files.push_back(out);
      }
      const auto reference = ReadMatchesText(files.front());
      for (size_t i = 1; i < files.size(); ++i) {
        const auto other = ReadMatchesText(files[i]);
        std::printf("%5dx%-5d %s reproduces %.1f %% of the %zu %s matches within 1 px "
                    "(%.1f %% within 3 px; %zu matches)\n",
                    w, h, precision_list[i].c_str(), 100 * rcm::SharedMatchShare(reference, other, 1.0),
                    reference.size(), precision_list.front().c_str(),
                    100 * rcm::SharedMatchShare(reference, other, 3.0), other.size());
      }
      if (!rcm_tool.empty()) {
        // The whole process, start-up included, on the pair written as PNGs.
        const auto [a, b] = BenchmarkPair(w, h, image0, image1);
        const std::string pa = (tmp / "a.png").string(), pb = (tmp / "b.png").string();
        cv::imwrite(pa, a);
        cv::imwrite(pb, b);
        for (const auto& p : precision_list) {
          std::ostringstream cmd;
          cmd << "'" << rcm_tool << "' match '" << pa << "' '" << pb << "' --method " << method
              << " --weights '" << weights << "' --threads " << threads << " --max-keypoints "
              << max_keypoints << " --precision " << p << " > /dev/null";
          std::vector<double> times;
          int failed = 0;
          for (int r = 0; r < repeats; ++r) {
            const auto t0 = Clock::now();
            const int rc = std::system(cmd.str().c_str());
            times.push_back(Seconds(t0, Clock::now()));
            if (rc != 0) failed = rc;
          }
          status |= failed;
          if (failed != 0) {  // a time of a process that failed is no figure
            std::printf("%5dx%-5d %s whole `rcm match` process failed (status %d)\n", w, h,
                        p.c_str(), failed);
            continue;
          }
          std::sort(times.begin(), times.end());
          std::printf("%5dx%-5d %s whole `rcm match` process %.3f s (min %.3f, %d runs)\n", w, h,
                      p.c_str(), times[times.size() / 2], times.front(), repeats);
        }
      }
    }
    std::filesystem::remove_all(tmp);
    return status == 0 ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
}
