// rcm_soak: one process matches many pairs through the library API
// (CreateMatcher → Match), of mixed sizes, with bad inputs interleaved, and
// reports resident memory over the first and last 100 pairs, that every bad
// input surfaced as an rcm::Error (and no good one did), and throughput.
//   rcm_soak --method rcm-lite --weights W [--pairs 1000] [--bad-every 10] [--keep-freed-memory]
//            [--kernel-cache N] [--trim-every N]
#include <CLI/CLI.hpp>
#include <malloc.h>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "rcm/io/image.h"
#include "rcm/matching/matcher.h"
#include "rcm/model/kernel_cache.h"
#include "rcm/util/check.h"
#include "rcm/util/malloc_tuning.h"

namespace {

double RssMb() {
  std::ifstream in("/proc/self/statm");
  long pages = 0, resident = 0;
  in >> pages >> resident;
  return resident * 4096.0 / 1e6;
}

// malloc's figures over all of glibc's arenas, from malloc_info's totals.
struct HeapStats {
  // Bytes the program holds right now: the arenas' memory less their free
  // chunks, plus mmapped blocks. A leak grows this.
  double in_use_mb = 0;
  // Bytes malloc has from the kernel: the arenas' memory, free chunks
  // included, plus mmapped blocks. Free memory malloc keeps grows this and
  // the RSS, not in_use_mb.
  double reserved_mb = 0;
};

HeapStats MallocStats() {
#if defined(__GLIBC__)
  char* buffer = nullptr;
  size_t length = 0;
  FILE* stream = open_memstream(&buffer, &length);
  if (stream == nullptr) return {};
  malloc_info(0, stream);
  std::fclose(stream);
  const std::string xml(buffer, length);
  std::free(buffer);
  // The totals follow the last </heap>.
  const size_t totals = xml.rfind("</heap>");
  auto attribute = [&](const std::string& tag) -> double {
    const size_t at = xml.find(tag, totals == std::string::npos ? 0 : totals);
    if (at == std::string::npos) return 0.0;
    const size_t size = xml.find("size=\"", at);
    return size == std::string::npos ? 0.0 : std::strtod(xml.c_str() + size + 6, nullptr);
  };
  const double reserved = attribute("<system type=\"current\"") + attribute("<total type=\"mmap\"");
  const double free_chunks = attribute("<total type=\"fast\"") + attribute("<total type=\"rest\"");
  return {(reserved - free_chunks) / 1e6, reserved / 1e6};
#else
  return {};
#endif
}

// The bad inputs, in turn: each must give an rcm::Error. A 5x5 image is bad
// only for RCM (smaller than its coarse stride); the classical matchers take it.
cv::Mat BadInput(int k, bool rcm_method) {
  if (!rcm_method && k % 4 == 1) k = 0;
  switch (k % 4) {
    case 0: return cv::Mat();                               // empty
    case 1: return cv::Mat(5, 5, CV_8UC1, cv::Scalar(9));   // smaller than the stride
    case 2: return cv::Mat(64, 64, CV_8UC2, cv::Scalar(1)); // 2 channels
    default: return cv::Mat(64, 64, CV_32FC1, cv::Scalar(0.5));  // float pixels
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Many pairs through one matcher: memory, errors, throughput"};
  std::string method = "rcm-lite", weights, samples = "/usr/share/doc/opencv-doc/examples/data";
  int pairs = 1000, bad_every = 10, threads = 2, seed = 1, min_side = 160, max_side = 480;
  app.add_option("--method", method)->capture_default_str();
  app.add_option("--weights", weights);
  app.add_option("--pairs", pairs)->capture_default_str();
  app.add_option("--bad-every", bad_every, "every N-th pair is a bad input")->capture_default_str();
  app.add_option("--threads", threads)->capture_default_str();
  app.add_option("--samples", samples)->capture_default_str();
  app.add_option("--min-side", min_side)->capture_default_str();
  app.add_option("--max-side", max_side)->capture_default_str();
  bool keep_freed = false;
  app.add_flag("--keep-freed-memory", keep_freed,
               "the allocator setting of the rcm tools (KeepFreedMemoryForReuse); by default glibc's, "
               "as a program linking the library has");
  int trim_every = 0;
  app.add_option("--trim-every", trim_every,
                 "call malloc_trim(0) after every N-th pair (0: never): hands free memory malloc "
                 "keeps back to the kernel, to tell it apart from memory in use")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  int kernel_cache = -1;
  app.add_option("--kernel-cache", kernel_cache,
                 "oneDNN kernel cache capacity (SetKernelCacheCapacity); -1 leaves oneDNN's (1024)")
      ->check(CLI::Range(-1, 1 << 30))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (keep_freed) rcm::KeepFreedMemoryForReuse();
  try {
    if (kernel_cache >= 0) rcm::SetKernelCacheCapacity(kernel_cache);
    std::vector<cv::Mat> images;
    for (const char* n : {"graf1.png", "graf3.png", "box.png", "box_in_scene.png"}) {
      images.push_back(rcm::ReadGrayImage(samples + "/" + n));
    }
    rcm::MatcherOptions o;
    o.method = rcm::ParseMatcherMethod(method);
    o.weights = weights;
    o.threads = threads;
    auto matcher = rcm::CreateMatcher(o);
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> side(min_side, max_side), pick(0, 3);
    std::vector<double> rss, heap, reserved;
    int bad = 0, bad_caught = 0, good = 0, good_failed = 0;
    long long matches = 0;
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < pairs; ++i) {
      const bool is_bad = bad_every > 0 && i % bad_every == bad_every - 1;
      cv::Mat a, b;
      auto sized = [&](const cv::Mat& m) {
        const int s = side(rng);
        const double f = static_cast<double>(s) / std::max(m.cols, m.rows);
        cv::Mat r;
        cv::resize(m, r, cv::Size(), f, f, cv::INTER_AREA);
        return r;
      };
      a = sized(images[pick(rng)]);
      b = is_bad ? BadInput(bad, rcm::IsRcm(o.method)) : sized(images[pick(rng)]);
      try {
        const rcm::Matches m = matcher->Match(a, b);
        matches += static_cast<long long>(m.size());
        if (is_bad) {
          std::fprintf(stderr, "pair %d: bad input %d gave no error\n", i, bad % 4);
        } else {
          ++good;
        }
      } catch (const rcm::Error& e) {
        if (is_bad) {
          ++bad_caught;
        } else {
          ++good_failed;
          std::fprintf(stderr, "pair %d: %s\n", i, e.what());
        }
      }
      bad += is_bad;
#if defined(__GLIBC__)
      if (trim_every > 0 && (i + 1) % trim_every == 0) malloc_trim(0);
#endif
      const HeapStats stats = MallocStats();
      rss.push_back(RssMb());
      heap.push_back(stats.in_use_mb);
      reserved.push_back(stats.reserved_mb);
      if ((i + 1) % 100 == 0) {
        const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        std::fprintf(stderr, "%d/%d pairs, %.2f pairs/s, resident %.1f MB, heap in use %.1f MB, malloc reserved %.1f MB\n",
                     i + 1, pairs, (i + 1) / t, rss.back(), heap.back(), reserved.back());
      }
    }
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    auto mean = [](const std::vector<double>& v, int from, int to) {
      double sum = 0;
      for (int i = from; i < to; ++i) sum += v[i];
      return sum / (to - from);
    };
    const int n = static_cast<int>(rss.size()), w = std::min(100, n);
    std::printf("%s, %d pairs (%d good, %d bad inputs), sides %d..%d px, %d threads\n",
                method.c_str(), pairs, good + good_failed, bad, min_side, max_side, threads);
    std::printf("oneDNN kernel cache capacity: %d\n", rcm::KernelCacheCapacity());
    std::printf("allocator: %s\n", keep_freed ? "freed memory kept for reuse (the rcm tools' setting)"
                                               : "glibc's defaults (a program linking the library)");
    std::printf("resident memory: first %d pairs %.1f MB (max %.1f), last %d pairs %.1f MB (max %.1f)\n",
                w, mean(rss, 0, w), *std::max_element(rss.begin(), rss.begin() + w), w, mean(rss, n - w, n),
                *std::max_element(rss.end() - w, rss.end()));
    std::printf("heap in use after each pair: first %d pairs %.1f MB (max %.1f), last %d pairs %.1f MB (max %.1f)\n",
                w, mean(heap, 0, w), *std::max_element(heap.begin(), heap.begin() + w), w,
                mean(heap, n - w, n), *std::max_element(heap.end() - w, heap.end()));
    std::printf("malloc reserved after each pair: first %d pairs %.1f MB, last %d pairs %.1f MB\n", w,
                mean(reserved, 0, w), w, mean(reserved, n - w, n));
    if (trim_every > 0) std::printf("malloc_trim(0) after every %d pairs\n", trim_every);
    std::printf("errors: %d of %d bad inputs raised rcm::Error; %d good pairs failed\n", bad_caught,
                bad, good_failed);
    std::printf("throughput: %.2f pairs/s (%.1f s), %lld matches\n", pairs / s, s, matches);
    return (bad_caught == bad && good_failed == 0) ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rcm_soak: %s\n", e.what());
    return 1;
  }
}
