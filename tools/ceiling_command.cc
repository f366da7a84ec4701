// `rcm ceiling --photos PACK`: the paper's "raising the ceiling" ablation
// (rcm/train/ceiling.h, docs/ceiling.md): ground-truth coarse matches of
// synthetic homography pairs under one-to-one / many-to-one assignment, with
// and without view switching, next to the paper's 260 %; with --weights also
// the model's predicted matches and precision with the switcher on, off and
// flipped (the paper's Table 4 format).
//   rcm ceiling --photos PACK [--pairs 200] [--variant rcm|rcm-lite] [--weights W]
//               [--size 320x240] [--max-scale 6] [--json OUT]
#include <torch/torch.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "rcm/train/ceiling.h"
#include "rcm/train/homography_pairs.h"
#include "rcm/train/photo_pack.h"
#include "rcm/util/check.h"
#include "rcm/util/cpus.h"
#include "tools/commands.h"
#include "tools/training_flags.h"

namespace rcm {
namespace {

struct CeilingCommandOptions {
  std::string photos;
  std::string split = "val";
  int pairs = CeilingOptions().num_pairs;
  std::string variant;  // "" = rcm, or the weights' variant
  std::string weights;
  std::string keypoints;  // "" = model with --weights, else corners
  int max_keypoints = CeilingOptions().max_keypoints;
  int pad_keypoints = 0;
  int model_pairs = ModelCeilingOptions().num_pairs;
  std::string size = "320x240";
  double max_scale = HomographyPairOptions().max_scale;
  uint64_t seed = 0;
  std::string json;
  int threads = 1;
  std::string device = "cpu";
};

constexpr double kPaperRatio = 2.6;  // the paper's "about 260 %"

std::string Fmt(const char* format, double v) {
  char s[64];
  std::snprintf(s, sizeof(s), format, v);
  return s;
}

std::string Percent(double ratio) { return Fmt("%.0f %%", 100 * ratio); }

// "mean (total)" of one setting.
std::string Cell(const CeilingTotals& t, CeilingRule r, CeilingView v) {
  return Fmt("%.1f", t.Mean(r, v)) + " (" + std::to_string(t.matches[r][v]) + ")";
}

void PrintCounts(const CeilingCounts& c, const std::string& what) {
  std::cout << "## Ground-truth coarse matches\n\n" << what << "\n\n";
  std::cout << "Per-pair mean (total) of GT coarse matches; ratio = many-to-one + switch "
               "over one-to-one, no switch (paper: about 260 %).\n\n";
  std::cout << "| zoom | pairs | one-to-one, no switch | many-to-one, no switch | "
               "one-to-one, switch | many-to-one, switch | ratio | paper |\n";
  std::cout << "|---|---:|---:|---:|---:|---:|---:|---:|\n";
  auto row = [&](const CeilingTotals& t, bool paper) {
    std::cout << "| " << t.Label() << " | " << t.pairs << " | " << Cell(t, kOneToOne, kSourceImage0)
              << " | " << Cell(t, kManyToOne, kSourceImage0) << " | "
              << Cell(t, kOneToOne, kSourceLargerScale) << " | "
              << Cell(t, kManyToOne, kSourceLargerScale) << " | "
              << Percent(t.Ratio(kManyToOne, kSourceLargerScale)) << " | "
              << (paper ? Percent(kPaperRatio) : "") << " |\n";
  };
  for (const auto& b : c.bins) row(b, false);
  row(c.all, true);
  std::cout << "\nIntermediate ratios (each against the setting named after \"/\"):\n\n";
  std::cout << "| zoom | many-to-one / one-to-one (no switch) | switch / no switch "
               "(one-to-one) | switch / no switch (many-to-one) | many-to-one / one-to-one "
               "(switch) |\n";
  std::cout << "|---|---:|---:|---:|---:|\n";
  auto ratios = [&](const CeilingTotals& t) {
    std::cout << "| " << t.Label() << " | "
              << Percent(t.Ratio(kManyToOne, kSourceImage0, kOneToOne, kSourceImage0)) << " | "
              << Percent(t.Ratio(kOneToOne, kSourceLargerScale, kOneToOne, kSourceImage0)) << " | "
              << Percent(t.Ratio(kManyToOne, kSourceLargerScale, kManyToOne, kSourceImage0))
              << " | "
              << Percent(t.Ratio(kManyToOne, kSourceLargerScale, kOneToOne, kSourceLargerScale))
              << " |\n";
  };
  for (const auto& b : c.bins) ratios(b);
  ratios(c.all);
  std::cout << "\nSource keypoints: " << Fmt("%.1f", c.keypoints / (2.0 * c.all.pairs))
            << " per image. Training switch label valid for " << c.switch_label_valid << " of "
            << c.all.pairs << " pairs, agreeing with the drawn scale in " << c.switch_label_agrees
            << ".\n";
}

void PrintModel(const ModelCeiling& m, const std::string& what) {
  std::cout << "\n## Model predictions (paper Table 4 format)\n\n" << what << "\n\n";
  std::cout << "| switcher | many-to-one #matches | precision | one-to-one #matches | "
               "precision |\n";
  std::cout << "|---|---:|---:|---:|---:|\n";
  for (int s = 0; s < 3; ++s) {
    const auto mode = static_cast<CeilingSwitch>(s);
    const auto& many = m.stats[s][kManyToOne];
    const auto& one = m.stats[s][kOneToOne];
    std::cout << "| " << CeilingSwitchName(mode) << " | " << Fmt("%.1f", m.Mean(mode, kManyToOne))
              << " | " << Fmt("%.3f", many.Precision()) << " | "
              << Fmt("%.1f", m.Mean(mode, kOneToOne)) << " | " << Fmt("%.3f", one.Precision())
              << " |\n";
  }
  std::cout << "\n#matches: per-pair mean; precision: share within 3 px of the GT warp. The "
               "switcher switched "
            << m.switched << " of " << m.pairs << " pairs and chose the larger-scale image as "
            << "source in " << m.switch_right << " of " << m.switch_known << " ("
            << m.switch_right_2to6 << " of " << m.switch_known_2to6
            << " pairs at 2-6x scale change).\n";
}

// (Not rcm/eval/report.h's WriteJsonFile: this command is also built against
// rcm_core alone, without OpenCV, for the GPU machine.)
void WriteJson(const std::string& path, const nlohmann::ordered_json& json) {
  std::ofstream out(path);
  RCM_CHECK(out.good(), "cannot write --json ", path);
  out << json.dump(2) << "\n";
  out.close();
  RCM_CHECK(out.good(), "writing --json ", path, " failed");
}

nlohmann::ordered_json TotalsJson(const CeilingTotals& t) {
  nlohmann::ordered_json j;
  j["zoom"] = t.Label();
  j["min_zoom"] = t.min_zoom;
  j["max_zoom"] = t.max_zoom;  // 0 = no upper bound
  j["pairs"] = t.pairs;
  const char* rule[2] = {"one_to_one", "many_to_one"};
  const char* view[2] = {"no_switch", "switch"};
  for (int r = 0; r < 2; ++r) {
    for (int v = 0; v < 2; ++v) {
      const std::string k = std::string(rule[r]) + "_" + view[v];
      j[k] = {{"total", t.matches[r][v]},
              {"mean", t.Mean(static_cast<CeilingRule>(r), static_cast<CeilingView>(v))}};
    }
  }
  j["ratio_many_to_one_switch"] = t.Ratio(kManyToOne, kSourceLargerScale);
  j["ratio_many_to_one_no_switch"] = t.Ratio(kManyToOne, kSourceImage0);
  j["ratio_one_to_one_switch"] = t.Ratio(kOneToOne, kSourceLargerScale);
  return j;
}

void RunCeiling(CeilingCommandOptions o) {
  const auto start = std::chrono::steady_clock::now();
  torch::set_num_threads(ThreadsOrAllCpus(o.threads));
  RCM_CHECK(o.variant.empty() || o.variant == "rcm" || o.variant == "rcm-lite",
            "--variant takes rcm or rcm-lite, got '", o.variant, "'");
  RCM_CHECK(o.split == "val" || o.split == "train", "--split takes val or train, got '", o.split,
            "'");
  RCM_CHECK(o.pairs > 0, "--pairs must be positive, got ", o.pairs);
  RCM_CHECK(o.model_pairs >= 0, "--model-pairs must be >= 0, got ", o.model_pairs);
  HomographyPairOptions pair_options;
  ParseSizeFlag(o.size, &pair_options.width, &pair_options.height);
  pair_options.max_scale = o.max_scale;
  pair_options.Check();
  CeilingOptions counting;
  counting.num_pairs = o.pairs;
  counting.seed = o.seed;
  counting.max_keypoints = o.max_keypoints;
  counting.pad_keypoints_to = o.pad_keypoints;
  if (!o.keypoints.empty()) counting.keypoints = ParseCeilingKeypoints(o.keypoints);
  if (!o.json.empty()) {
    const auto dir = std::filesystem::path(o.json).parent_path();
    RCM_CHECK(dir.empty() || std::filesystem::is_directory(dir), "cannot write --json ", o.json,
              ": folder ", dir.string(), " does not exist");
  }
  RCM_CHECK(std::filesystem::exists(o.photos), "photo pack ", o.photos, " does not exist");

  // The model first, so that a bad weights file fails before the long part.
  RcmModel model{nullptr};
  Variant variant = o.variant == "rcm-lite" ? Variant::kRcmLite : Variant::kRcm;
  if (!o.weights.empty()) {
    model = LoadRcmModel(o.weights, torch::Device(o.device));
    RCM_CHECK(o.variant.empty() || model->config.variant == variant, "--variant ", o.variant,
              " does not match the weights ", o.weights, " (", VariantName(model->config.variant),
              ")");
    variant = model->config.variant;
    if (o.keypoints.empty()) counting.keypoints = CeilingKeypoints::kModel;
  }
  RCM_CHECK(counting.keypoints != CeilingKeypoints::kModel || model,
            "--keypoints model needs --weights");
  counting.coarse_stride = ModelConfig(variant).coarse_stride();
  counting.Check();

  const PhotoPack pack = ReadPhotoPack(o.photos);
  auto photos = std::make_shared<const PhotoPack>(pack.Split(ParsePhotoSplit(o.split)));
  RCM_CHECK(photos->size() > 0, "photo pack ", o.photos, " has no ", o.split,
            " photos (try --split ", o.split == "val" ? "train" : "val", ")");
  const HomographyPairSource source(photos, pair_options);

  const CeilingCounts counts =
      CountGroundTruthMatches(source, counting, model ? model.get() : nullptr);
  const std::string what =
      std::to_string(o.pairs) + " pairs from the " + o.split + " split (" +
      std::to_string(photos->size()) + " photos) of " + o.photos + ": " + source.Describe() +
      ", seed " + std::to_string(o.seed) + "; target grid stride " +
      std::to_string(counting.coarse_stride) + " (" + VariantName(variant) +
      "); source keypoints: " + CeilingKeypointsName(counting.keypoints) + ", at most " +
      std::to_string(counting.max_keypoints) + " per image" +
      (counting.keypoints == CeilingKeypoints::kGrid ? " (grid: all)" : "") +
      (counting.pad_keypoints_to > 0
           ? ", topped up to " + std::to_string(counting.pad_keypoints_to) + " with random points"
           : std::string()) +
      ".";
  PrintCounts(counts, what);

  nlohmann::ordered_json json;
  json["photos"] = o.photos;
  json["split"] = o.split;
  json["pair_source"] = source.Describe();
  json["seed"] = o.seed;
  json["variant"] = VariantName(variant);
  json["coarse_stride"] = counting.coarse_stride;
  json["keypoints"] = CeilingKeypointsName(counting.keypoints);
  json["max_keypoints"] = counting.max_keypoints;
  json["pad_keypoints_to"] = counting.pad_keypoints_to;
  json["paper_ratio"] = kPaperRatio;
  json["all"] = TotalsJson(counts.all);
  json["bins"] = nlohmann::ordered_json::array();
  for (const auto& b : counts.bins) json["bins"].push_back(TotalsJson(b));
  json["switch_label_valid"] = counts.switch_label_valid;
  json["switch_label_agrees"] = counts.switch_label_agrees;
  json["pairs"] = nlohmann::ordered_json::array();
  for (const auto& p : counts.pairs) {
    json["pairs"].push_back({{"name", p.name},
                             {"scale", p.scale},
                             {"switched", p.switched},
                             {"keypoints", {p.keypoints[0], p.keypoints[1]}},
                             {"one_to_one_no_switch", p.matches[kOneToOne][kSourceImage0]},
                             {"many_to_one_no_switch", p.matches[kManyToOne][kSourceImage0]},
                             {"one_to_one_switch", p.matches[kOneToOne][kSourceLargerScale]},
                             {"many_to_one_switch", p.matches[kManyToOne][kSourceLargerScale]}});
  }

  if (model && o.model_pairs > 0) {
    ModelCeilingOptions mo;
    mo.num_pairs = o.model_pairs;
    mo.seed = o.seed;
    mo.inference.max_keypoints = o.max_keypoints;
    const ModelCeiling m = EvaluateModelCeiling(*model, source, mo);
    PrintModel(m, std::to_string(m.pairs) + " pairs (the first of the above), weights " +
                      o.weights + ", at most " + std::to_string(o.max_keypoints) +
                      " keypoints, match threshold " + Fmt("%g", mo.inference.match_threshold) +
                      ".");
    nlohmann::ordered_json mj;
    mj["weights"] = o.weights;
    mj["pairs"] = m.pairs;
    mj["switched"] = m.switched;
    mj["switch_right"] = m.switch_right;
    mj["switch_known"] = m.switch_known;
    mj["switch_right_2to6"] = m.switch_right_2to6;
    mj["switch_known_2to6"] = m.switch_known_2to6;
    for (int s = 0; s < 3; ++s) {
      const auto mode = static_cast<CeilingSwitch>(s);
      for (int r = 0; r < 2; ++r) {
        const auto& st = m.stats[s][r];
        mj[CeilingSwitchName(mode)][r == kManyToOne ? "many_to_one" : "one_to_one"] = {
            {"matches", st.matches},
            {"mean_matches", m.Mean(mode, static_cast<CeilingRule>(r))},
            {"precision", st.Precision()}};
      }
    }
    json["model"] = mj;
  }
  if (!o.json.empty()) {
    WriteJson(o.json, json);
    std::cerr << "rcm ceiling: wrote " << o.json << std::endl;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::cerr << "rcm ceiling: " << Fmt("%.1f", seconds) << " s" << std::endl;
}

}  // namespace

void AddCeilingCommand(CLI::App& app) {
  auto o = std::make_shared<CeilingCommandOptions>();
  CLI::App* cmd = app.add_subcommand(kCeilingCommand.name, kCeilingCommand.description);
  cmd->add_option("--photos", o->photos, "photo pack (.safetensors, see docs/training_data.md)")
      ->required();
  cmd->add_option("--split", o->split, "photos of this split: val or train")->capture_default_str();
  cmd->add_option("--pairs", o->pairs, "pairs for the GT count")->capture_default_str();
  cmd->add_option("--variant", o->variant,
                  "rcm (stride 8) or rcm-lite (stride 16); default rcm, or the weights' variant");
  cmd->add_option("--weights", o->weights,
                  "weights or a training checkpoint: adds the model table and uses the "
                  "model's keypoints for the GT count");
  cmd->add_option("--keypoints", o->keypoints,
                  "source keypoints of the GT count: corners, grid or model "
                  "(default: model with --weights, else corners)");
  cmd->add_option("--max-keypoints", o->max_keypoints, "keypoints per image")
      ->capture_default_str();
  cmd->add_option("--pad-keypoints", o->pad_keypoints,
                  "GT count: top keypoints up to this many with random points, as in "
                  "training (0: off)")
      ->capture_default_str();
  cmd->add_option("--model-pairs", o->model_pairs,
                  "pairs for the model table (the first of the GT pairs; 0: none)")
      ->capture_default_str();
  cmd->add_option("--size", o->size, "image size WxH of the pairs")->capture_default_str();
  cmd->add_option("--max-scale", o->max_scale, "largest scale change of the pairs")
      ->capture_default_str();
  cmd->add_option("--seed", o->seed, "seed of the pairs")->capture_default_str();
  cmd->add_option("--json", o->json, "also write the numbers (and per-pair counts) here");
  cmd->add_option("--threads", o->threads, "LibTorch intra-op threads (0: one per CPU available)")
      ->capture_default_str();
  cmd->add_option("--device", o->device, "cpu, cuda, cuda:N (the model part)")
      ->capture_default_str();
  cmd->callback([o] { RunCeiling(*o); });
}

}  // namespace rcm
