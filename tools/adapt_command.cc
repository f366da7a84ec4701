// `rcm adapt MAP [--minutes 10]`: the shipped RCM fitted to a map's own scene,
// kept in the map only when its rule says it is better (rcm/adapt/adapt.h;
// docs/localization.md, "rcm adapt").
#include <CLI/CLI.hpp>
#include <iomanip>
#include <iostream>
#include <memory>

#include <torch/torch.h>

#include "rcm/adapt/adapt.h"
#include "rcm/util/cpus.h"
#include "tools/commands.h"

namespace rcm {
namespace {

struct AdaptCommandOptions {
  AdaptOptions adapt;
  int threads = 2;
};

void RunAdapt(AdaptCommandOptions c) {
  torch::set_num_threads(ThreadsOrAllCpus(c.threads));
  c.adapt.progress = &std::cerr;
  const AdaptResult r = AdaptToMap(c.adapt);
  std::cout << r.decision << "\n";
  if (r.kept) {
    std::cout << "weights written to " << r.weights.string()
              << "; rcm localize " << c.adapt.map << " uses them (--weights overrides)\n";
  }
  std::cout << "report: " << r.report.string() << " (" << std::fixed << std::setprecision(1)
            << r.seconds / 60 << " min)\n";
}

}  // namespace

void AddAdaptCommand(CLI::App& app) {
  auto c = std::make_shared<AdaptCommandOptions>();
  AdaptOptions& o = c->adapt;
  CLI::App* cmd = app.add_subcommand(kAdaptCommand.name, kAdaptCommand.description);
  cmd->add_option("map", o.map, "rcm sfm output folder (or a folder with a COLMAP text model)")
      ->required();
  cmd->add_option("--map-images", o.map_images,
                  "folder the map's image names are relative to (default: the folder rcm sfm "
                  "recorded)");
  cmd->add_option("--method", o.method, "rcm or rcm-lite")
      ->check(CLI::IsMember({"rcm", "rcm-lite"}))
      ->capture_default_str();
  cmd->add_option("--weights", o.weights, "the weights adapted and judged against (default: the "
                                          "shipped ones)");
  cmd->add_option("--minutes", o.minutes,
                  "fine-tuning time; supervision and judging come on top (about 1 min, and "
                  "2 x 1.5 s per judging pair at 640 px on 2 cores)")
      ->capture_default_str();
  cmd->add_option("--photos", o.photos,
                  "photo pack for the synthetic homography half of training (default: the "
                  "map's own training photos)");
  cmd->add_option("--held-share", o.split.held_share,
                  "share of the map's images held aside to judge (at least 2)")
      ->capture_default_str();
  cmd->add_option("--alpha", o.alpha,
                  "share of the fine-tuned weights in the result, the rest the start's (WiSE-FT)")
      ->capture_default_str();
  cmd->add_option("--rule", o.rule,
                  "what decides: localize (the held-aside images localised in the map of the "
                  "others) or pairs (pose AUC on pairs with a held-aside image)")
      ->check(CLI::IsMember({"localize", "pairs"}))
      ->capture_default_str();
  cmd->add_option("--max-judging-pairs", o.split.max_judging_pairs,
                  "--rule pairs: judging pairs at most, an equal share per held-aside image (0: all)")
      ->capture_default_str();
  cmd->add_option("--seeds", o.seeds, "RANSAC seeds of the judging pairs (--rule pairs; as rcm eval pose --seeds)")
      ->capture_default_str();
  cmd->add_option("--judge-long-side", o.judge_long_side,
                  "--rule pairs: judging pairs matched at most this long side, px (0: the photos' size; "
                  "the default is rcm localize's)")
      ->capture_default_str();
  cmd->add_flag("--freeze-norm-statistics", o.freeze_norm_statistics,
                "fine-tune with the BatchNorms' running statistics kept (rcm train "
                "--freeze-norm-statistics)");
  cmd->add_option("--threads", c->threads, "LibTorch threads (0: one per CPU)")
      ->capture_default_str();
  cmd->add_option("--colmap", o.colmap, "the COLMAP executable")->capture_default_str();
  cmd->add_flag("--force", o.force,
                "run again over MAP/adapt/ and replace the weights an earlier run kept");
  cmd->callback([c] { RunAdapt(*c); });
}

}  // namespace rcm
