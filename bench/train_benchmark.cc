// rcm_train_benchmark: training throughput at the default configuration
// (issue 4): one step = forward, supervision, losses, backward, clipping and
// AdamW, on 320×240 pairs, batch 1, 1024 source keypoints, for RCM and
// RCM-Lite with the extractor frozen (the paper) or trained. Pairs are the
// synthetic homography pairs of rcm/train/synthetic_pair_source.h, loaded on
// built before the timing (not in the step time); weights are random (seeded).
// Reports wall time per step and process CPU time per step: on a shared,
// loaded machine wall time overstates the cost, and CPU time / threads is
// what the step would take with the cores to itself (if it scaled perfectly).
//
//   rcm_train_benchmark [--threads 2] [--steps 4] [--size 320x240] [--batch 1]
//                       [--variants rcm,rcm-lite] [--frozen both|yes|no]
//                       [--profile trace.json]
// --profile writes LibTorch's operator trace of the timed steps of the first
// configuration, with input shapes (Chrome trace format: chrome://tracing or
// any JSON reader).
#include <chrono>
#include <ctime>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <torch/csrc/autograd/profiler_legacy.h>
#include <torch/torch.h>

#include "rcm/train/synthetic_pair_source.h"
#include "rcm/train/trainer.h"
#include "rcm/util/malloc_tuning.h"

namespace {

namespace profiler = torch::autograd::profiler;

void StartTrace() {
  profiler::enableProfilerLegacy(
      profiler::ProfilerConfig(profiler::ProfilerState::CPU, /*report_input_shapes=*/true));
}

// Pairs each operator's push and pop events (per thread) into one "X" event
// whose args hold the input shapes.
void WriteTrace(const std::string& path) {
  const profiler::thread_event_lists lists = profiler::disableProfilerLegacy();
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) throw std::runtime_error("cannot write the trace " + path);
  std::fprintf(f, "[\n");
  bool first = true;
  for (const auto& list : lists) {
    std::vector<const profiler::LegacyEvent*> open;
    for (const auto& e : list) {
      if (e.kind() == profiler::EventKind::PushRange) {
        open.push_back(&e);
      } else if (e.kind() == profiler::EventKind::PopRange && !open.empty()) {
        const profiler::LegacyEvent& start = *open.back();
        open.pop_back();
        std::string shapes;
        for (const auto& shape : start.shapes()) {
          shapes += shapes.empty() ? "[" : ",[";
          for (size_t i = 0; i < shape.size(); ++i) {
            shapes += (i ? "," : "") + std::to_string(shape[i]);
          }
          shapes += "]";
        }
        std::fprintf(f, "%s{\"name\":\"%s\",\"ph\":\"X\",\"ts\":%.3f,\"dur\":%.3f,"
                     "\"tid\":%llu,\"pid\":0,\"args\":{\"shapes\":\"%s\"}}\n",
                     first ? "" : ",", start.name(), start.cpuUs(), start.cpuElapsedUs(e),
                     static_cast<unsigned long long>(start.threadId()), shapes.c_str());
        first = false;
      }
    }
  }
  std::fprintf(f, "]\n");
  std::fclose(f);
}

}  // namespace

int main(int argc, char** argv) {
  rcm::KeepFreedMemoryForReuse();
  CLI::App app{"Training throughput (seconds per step, pairs per second)"};
  int threads = 2, steps = 4, batch = 1, keypoints = 1024;
  std::string size = "320x240", variants = "rcm,rcm-lite", frozen = "both", profile;
  app.add_option("--threads", threads, "intra-op threads")->capture_default_str();
  app.add_option("--steps", steps, "timed steps (after one warm-up step)")->capture_default_str();
  app.add_option("--size", size, "WxH")->capture_default_str();
  app.add_option("--batch", batch, "pairs per step")->capture_default_str();
  app.add_option("--keypoints", keypoints, "source keypoints (and top-up)")->capture_default_str();
  app.add_option("--variants", variants, "comma-separated: rcm, rcm-lite")->capture_default_str();
  app.add_option("--frozen", frozen, "both, yes or no")->capture_default_str();
  app.add_option("--profile", profile, "write an operator trace of the first configuration");
  CLI11_PARSE(app, argc, argv);
  int w = 0, h = 0;
  if (std::sscanf(size.c_str(), "%dx%d", &w, &h) != 2) return 2;
  torch::set_num_threads(threads);

  rcm::SyntheticPairOptions po;
  po.width = w;
  po.height = h;
  po.items = 64;
  po.fixed_items = false;
  po.max_scale = 2.0;
  auto source = std::make_shared<rcm::SyntheticPairSource>(po);

  std::vector<bool> freeze_settings;
  if (frozen != "no") freeze_settings.push_back(true);
  if (frozen != "yes") freeze_settings.push_back(false);
  std::printf("%-9s %-8s %10s %10s %10s %10s  (%s, batch %d, %d keypoints, %d threads)\n",
              "variant", "extractor", "s/step", "min s/step", "pairs/s", "CPU s/step",
              size.c_str(), batch, keypoints, threads);
  std::stringstream list(variants);
  std::string name;
  while (std::getline(list, name, ',')) {
    for (bool freeze : freeze_settings) {
      rcm::TrainerOptions o;
      o.variant = name == "rcm-lite" ? rcm::Variant::kRcmLite : rcm::Variant::kRcm;
      o.batch_size = batch;
      o.max_keypoints = keypoints;
      o.pad_keypoints_to = keypoints;
      o.freeze_extractor = freeze;
      o.steps = steps + 1;
      o.warmup_steps = 0;
      o.progress = false;
      o.output_dir = (std::filesystem::temp_directory_path() /
                      ("rcm_train_benchmark_" + std::to_string(::getpid())))
                         .string();
      o.force = true;
      std::filesystem::remove_all(o.output_dir);
      rcm::Trainer trainer(o, source);
      rcm::DataLoaderOptions dl;
      dl.batch_size = batch;
      dl.workers = 1;
      dl.size_multiple = trainer.model()->config.size_multiple();
      std::vector<rcm::Batch> batches;
      {
        rcm::DataLoader loader(source, dl);
        for (int s = 0; s <= steps; ++s) batches.push_back(loader.Next());
      }
      double total = 0, best = 1e30, fwd = 0, loss = 0, bwd = 0, upd = 0, cpu = 0;
      const bool tracing = !profile.empty();
      for (int s = 0; s <= steps; ++s) {
        if (s == 1 && tracing) StartTrace();
        const std::clock_t c0 = std::clock();
        const rcm::StepStats st = trainer.Step(batches[s]);
        const double c = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
        if (s == 0) continue;  // warm-up: first-touch allocations
        cpu += c / steps;
        total += st.seconds;
        fwd += st.forward_seconds / steps;
        loss += st.loss_seconds / steps;
        bwd += st.backward_seconds / steps;
        upd += st.update_seconds / steps;
        best = std::min(best, st.seconds);
      }
      if (tracing) {
        WriteTrace(profile);
        std::printf("operator trace: %s\n", profile.c_str());
        profile.clear();
      }
      const double mean = total / steps;
      std::printf("%-9s %-8s %10.3f %10.3f %10.2f %10.3f   forward %.2f, losses+fine %.2f, "
                  "backward %.2f, AdamW %.2f\n",
                  name.c_str(), freeze ? "frozen" : "trained", mean, best, batch / mean, cpu,
                  fwd, loss, bwd, upd);
      std::fflush(stdout);
      std::filesystem::remove_all(o.output_dir);
    }
  }
  return 0;
}
