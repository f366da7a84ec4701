// rcm_startup_benchmark: where a one-pair `rcm match` spends its time before
// and around its first pair (issue 20, item 2), and whole-process times.
//   rcm_startup_benchmark --rcm build/tools/rcm --image0 A --image1 B [--resize 640] [--repeats 5]
// Prints, as medians over the repeats (each a fresh process):
//   - whole processes: `rcm --help`, `rcm match --method sift`, `rcm match` (RCM);
//   - inside a process linked like `rcm` (no LibTorch until asked for): the
//     time before main, loading the learned matchers (LibTorch), making the
//     matcher (weights), reading the images, the first pair, and warm pairs.
// Like rcm_match_benchmark, it sets the tools' allocator (KeepFreedMemoryForReuse).
#include <time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "rcm/matching/learned_matchers.h"
#include "rcm/matching/matcher.h"
#include "rcm/util/malloc_tuning.h"

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Seconds since this process started (its start time in /proc/self/stat,
// in clock ticks since boot: 10 ms resolution).
double SecondsSinceProcessStart() {
  std::ifstream in("/proc/self/stat");
  std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::istringstream fields(stat.substr(stat.rfind(')') + 2));
  std::string field;
  for (int i = 3; i <= 22 && fields >> field; ++i) {
  }
  const double start = std::stod(field) / static_cast<double>(sysconf(_SC_CLK_TCK));
  timespec now{};
  clock_gettime(CLOCK_BOOTTIME, &now);
  return now.tv_sec + now.tv_nsec * 1e-9 - start;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

double TimeCommand(const std::string& command) {
  const auto t0 = Clock::now();
  const int status = std::system((command + " > /dev/null 2>&1").c_str());
  if (status != 0) throw std::runtime_error("failed (" + std::to_string(status) + "): " + command);
  return Seconds(t0, Clock::now());
}

// The phases of one RCM pair in this process, printed as "name seconds" lines.
int RunPhases(const std::string& weights, const std::string& image0, const std::string& image1,
              int resize, int threads, int warm_pairs) {
  std::printf("before_main %.3f\n", SecondsSinceProcessStart());
  auto t = Clock::now();
  auto phase = [&](const char* name) {
    const auto now = Clock::now();
    std::printf("%s %.3f\n", name, Seconds(t, now));
    t = now;
  };
  rcm::LearnedMatchers();
  phase("load_learned_matchers");
  rcm::MatcherOptions o;
  o.weights = weights;
  o.threads = threads;
  o.resize_long_side = resize;
  auto matcher = rcm::CreateMatcher(o);
  phase("create_matcher");
  const cv::Mat a = rcm::ReadImageForMethod(image0, o.method);
  const cv::Mat b = rcm::ReadImageForMethod(image1, o.method);
  phase("read_images");
  matcher->Match(a, b);
  phase("first_pair");
  std::vector<double> warm;
  for (int i = 0; i < warm_pairs; ++i) {
    matcher->Match(a, b);
    const auto now = Clock::now();
    warm.push_back(Seconds(t, now));
    t = now;
  }
  std::printf("warm_pair %.3f\n", Median(warm));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  rcm::KeepFreedMemoryForReuse();
  CLI::App app{"Start-up of rcm: whole processes and the phases of a first pair"};
  std::string rcm_tool, weights, image0, image1;
  bool phases_only = false;
  int resize = 640, threads = 2, repeats = 5, warm_pairs = 2;
  app.add_option("--rcm", rcm_tool, "the rcm executable")->required();
  app.add_option("--weights", weights, "RCM weights (default: the shipped model)");
  app.add_option("--image0", image0, "first image")->required();
  app.add_option("--image1", image1, "second image")->required();
  app.add_option("--resize", resize, "long side for RCM");
  app.add_option("--threads", threads, "threads");
  app.add_option("--repeats", repeats, "processes per figure (median reported)");
  app.add_option("--warm-pairs", warm_pairs, "pairs after the first, in the phase breakdown");
  app.add_flag("--phases-only", phases_only, "internal: print this process's phases");
  CLI11_PARSE(app, argc, argv);
  try {
    if (weights.empty()) weights = rcm::DefaultWeightsPath(rcm::MatcherMethod::kRcm);
    if (phases_only) return RunPhases(weights, image0, image1, resize, threads, warm_pairs);

    const std::string q = "'", pair = " '" + image0 + "' '" + image1 + "'";
    const std::string threads_flag = " --threads " + std::to_string(threads);
    const std::vector<std::pair<std::string, std::string>> commands = {
        {"rcm --help", q + rcm_tool + q + " --help"},
        {"rcm match --method sift",
         q + rcm_tool + q + " match --method sift" + pair + threads_flag},
        {"rcm match (RCM)", q + rcm_tool + q + " match" + pair + " --weights '" + weights +
                                "' --resize " + std::to_string(resize) + threads_flag},
    };
    std::map<std::string, std::vector<double>> phases;
    std::vector<std::string> order;
    std::vector<std::vector<double>> whole(commands.size());
    for (int r = 0; r < repeats; ++r) {
      for (size_t c = 0; c < commands.size(); ++c)
        whole[c].push_back(TimeCommand(commands[c].second));
      // The phases, in a fresh process of this program.
      std::ostringstream cmd;
      cmd << "'" << argv[0] << "' --phases-only --rcm '" << rcm_tool << "' --weights '" << weights
          << "'"
          << " --image0 '" << image0 << "' --image1 '" << image1 << "' --resize " << resize
          << " --threads " << threads << " --warm-pairs " << warm_pairs;
      FILE* pipe = popen(cmd.str().c_str(), "r");
      if (pipe == nullptr) throw std::runtime_error("cannot run " + cmd.str());
      char name[64];
      double seconds = 0;
      while (std::fscanf(pipe, "%63s %lf", name, &seconds) == 2) {
        if (!phases.count(name)) order.push_back(name);
        phases[name].push_back(seconds);
      }
      if (pclose(pipe) != 0) throw std::runtime_error("failed: " + cmd.str());
    }
    std::printf("whole processes (median of %d):\n", repeats);
    for (size_t c = 0; c < commands.size(); ++c) {
      std::printf("  %-26s %6.3f s  (min %.3f)\n", commands[c].first.c_str(), Median(whole[c]),
                  *std::min_element(whole[c].begin(), whole[c].end()));
    }
    std::printf("one RCM pair in a process linked like rcm (median of %d):\n", repeats);
    double before_warm = 0;
    for (const auto& name : order) {
      const double m = Median(phases[name]);
      std::printf("  %-26s %6.3f s\n", name.c_str(), m);
      if (name != "warm_pair") before_warm += m;
    }
    const double warm = Median(phases["warm_pair"]);
    std::printf(
        "  start-up beyond a warm pair: %.3f s (the phases up to the first pair, less a "
        "warm pair)\n",
        before_warm - warm);
    std::printf("  whole rcm match less the warm pair: %.3f s\n", Median(whole[2]) - warm);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rcm_startup_benchmark: %s\n", e.what());
    return 1;
  }
  return 0;
}
