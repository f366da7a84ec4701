// `rcm localize MAP [--map-images DIR] --queries Q --output RESULTS`: photos
// located in a map (rcm/localization/localizer.h), and `rcm eval localize
// RESULTS GROUND_TRUTH` (rcm/localization/localization_evaluation.h).
#include <CLI/CLI.hpp>
#include <iomanip>
#include <iostream>
#include <memory>
#include <string>

#include "rcm/eval/report.h"
#include "rcm/localization/localization_evaluation.h"
#include "rcm/localization/localizer.h"
#include "rcm/localization/retrieval_evaluation.h"
#include "rcm/util/check.h"
#include "rcm/util/cpus.h"
#include "tools/commands.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

struct LocalizeCommandOptions {
  LocalizeOptions localize;
  std::string resize = "auto";
  int threads = 0;
};

void RunLocalizeCommand(LocalizeCommandOptions c) {
  LocalizeOptions& o = c.localize;
  if (c.resize != "auto") o.match_long_side = ParseResize(c.resize);
  o.matcher.threads = ThreadsOrAllCpus(c.threads);
  o.progress = &std::cerr;
  const LocalizeResult r = Localize(o);
  int resumed = 0;
  double seconds = 0;
  int timed = 0, zoomed = 0, retried = 0;
  QueryLocalization::Stages stages;  // summed over the queries timed here
  for (const auto& q : r.queries) {
    resumed += q.resumed;
    zoomed += q.zoomed;
    if (q.resumed) continue;
    retried += q.retried_full_size;
    seconds += q.seconds, ++timed;
    stages += q.stages;
  }
  std::cout << "map: " << r.map_images << " images, " << r.map_points << " points\n"
            << "localised: " << r.localized << " of " << r.queries.size() << " queries";
  if (resumed) std::cout << " (" << resumed << " from an earlier run)";
  if (timed) std::cout << ", " << std::fixed << std::setprecision(2) << seconds / timed << " s per query";
  if (zoomed) std::cout << "; overlap zoom kept for " << zoomed << " query-map pairs";
  if (retried) std::cout << "; " << retried << " matched again at full size";
  std::cout << "\n";
  if (timed) {
    const double n = timed;
    std::cout << std::setprecision(2) << "seconds per query by stage: retrieval "
              << stages.retrieval / n << ", extraction " << stages.extraction / n
              << ", matching " << stages.matching / n << ", alignment " << stages.alignment / n
              << ", pose " << stages.pose / n << ", the rest "
              << (seconds - stages.Total()) / n << "\n";
  }
  for (const auto& q : r.queries) {
    if (!q.localized) std::cout << "  not localised: " << q.name << ": " << q.failure << "\n";
  }
  std::cout << "results: " << o.output << "\nlog: " << r.log.string() << "\n";
  RCM_CHECK(r.localized > 0, "no query was localised (reasons above and in ", r.log.string(), ")");
}

// Before any work: the folder of --json (when given) exists.
void CheckJsonFolder(const std::string& json) {
  const auto dir = fs::path(json).parent_path();
  RCM_CHECK(json.empty() || dir.empty() || fs::is_directory(dir), "cannot write --json ", json,
            ": folder ", dir.string(), " does not exist");
}

struct EvalLocalizeOptions {
  std::string results, ground_truth, map, json, label = "results";
};

void RunEvalLocalize(const EvalLocalizeOptions& c) {
  CheckJsonFolder(c.json);
  LocalizationEvaluationOptions o;
  o.map = c.map;
  const LocalizationEvaluation e = EvaluateLocalization(c.results, c.ground_truth, o);
  std::cout << LocalizationTable({{c.label, e}});
  if (e.aligned) {
    std::cout << "aligned by " << e.alignment_inliers << " of " << e.alignment_cameras
              << " map cameras\n";
  }
  for (const auto& q : e.per_query) {
    std::cout << "  " << q.name << ": ";
    if (!q.localized) {
      std::cout << "not localised\n";
    } else {
      std::cout << std::fixed << std::setprecision(4) << q.position_error_m << " m, "
                << std::setprecision(3) << q.rotation_error_deg << " deg\n";
    }
  }
  if (!c.json.empty()) {
    WriteJsonFile(c.json, ToJson(e));
    std::cout << "wrote " << c.json << "\n";
  }
}

struct EvalRetrievalOptions {
  RetrievalEvaluationOptions evaluation;
  std::string cameras, images, json;
};

void RunEvalRetrieval(const EvalRetrievalOptions& c) {
  CheckJsonFolder(c.json);
  const RetrievalEvaluation e = EvaluateRetrieval(c.cameras, c.images, c.evaluation);
  std::cout << "retrieval (" << e.descriptor << "), " << e.images << " photos, each the query "
            << "against the others: recall of its " << e.neighbours
            << " nearest views by optical axis among the K retrieved\n| K |";
  for (const auto& [k, r] : e.recall) std::cout << " " << k << " |";
  std::cout << "\n|---|";
  for (size_t i = 0; i < e.recall.size(); ++i) std::cout << "---|";
  std::cout << "\n| recall |";
  for (const auto& [k, r] : e.recall) std::cout << " " << std::fixed << std::setprecision(3) << r << " |";
  std::cout << "\n" << std::setprecision(1) << e.seconds << " s\n";
  if (!c.json.empty()) {
    nlohmann::ordered_json j = {{"descriptor", e.descriptor},
                                {"images", e.images},
                                {"neighbours", e.neighbours},
                                {"seconds", e.seconds}};
    for (const auto& [k, r] : e.recall) j["recall"].push_back({{"k", k}, {"recall", r}});
    WriteJsonFile(c.json, j);
    std::cout << "wrote " << c.json << "\n";
  }
}

}  // namespace

void AddLocalizeCommand(CLI::App& app) {
  auto c = std::make_shared<LocalizeCommandOptions>();
  LocalizeOptions& o = c->localize;
  CLI::App* cmd = app.add_subcommand(
      "localize", "Locate query photos in a map (an rcm sfm output): match them with the map's "
                  "images, 2D-3D correspondences through its points, P3P LO-RANSAC; hloc's "
                  "results file");
  cmd->add_option("map", o.map, "rcm sfm output folder, or a folder with a COLMAP text model")
      ->required();
  cmd->add_option("--map-images", o.map_images,
                  "folder the map's image names are relative to (default: the folder an rcm "
                  "sfm map read, recorded in its image_folder.json; needed for COLMAP models "
                  "made elsewhere)");
  cmd->add_option("--queries", o.queries,
                  "folder of query photos, or hloc's query list (NAME MODEL W H PARAMS...)")
      ->required();
  cmd->add_option("--query-images", o.query_images, "with a query list: its photos' folder");
  cmd->add_option("--camera", o.camera,
                  "query intrinsics in px without a list: f, fx,fy or fx,fy,cx,cy (default: EXIF)");
  cmd->add_option("--output", o.output,
                  "results file (NAME QW QX QY QZ TX TY TZ); its log beside it, .log.jsonl")
      ->required();
  cmd->add_option("--pairs", o.pairs, "hloc pairs file: query map-image per line");
  cmd->add_option("--retrieval", o.retrieval,
                  "without --pairs: the K map images most like the query (0: all)")
      ->capture_default_str();
  cmd->add_option("--retrieval-descriptor", o.retrieval_options.descriptor,
                  "the retrieval's global descriptor: vlad (VLAD of RootSIFT, vocabulary from "
                  "the map) or tiny (32x24 tiny images)")
      ->check(CLI::IsMember({"vlad", "tiny"}))
      ->capture_default_str();
  cmd->add_option("--method", o.method, "rcm, rcm-lite, sift, orb, akaze, alike-n, alike-l")
      ->capture_default_str();
  cmd->add_option("--correspondences", o.correspondences,
                  "2D-3D correspondences: snap (match as usual, then --snap-radius) or keypoints "
                  "(RCM only: the map image is the source with its triangulated keypoints)")
      ->check(CLI::IsMember({"keypoints", "snap"}))
      ->capture_default_str();
  cmd->add_option("--snap-radius", o.snap_radius,
                  "px: with snap, a match takes the 3-D point of the map keypoint this near")
      ->capture_default_str();
  cmd->add_option("--refine", o.refine,
                  "query points aligned at the photos' resolution to the map keypoints: lk "
                  "(Lucas-Kanade), none, or auto (lk for rcm and rcm-lite)")
      ->check(CLI::IsMember({"auto", "lk", "none"}))
      ->capture_default_str();
  cmd->add_option("--refine-window", o.refinement.window, "px, odd: the refinement's window")
      ->capture_default_str();
  cmd->add_option("--refine-max-back-error", o.refinement.max_back_error,
                  "px: a refined point must align back to its map keypoint this closely")
      ->capture_default_str();
  cmd->add_option("--max-error", o.pose.max_reprojection_error, "PnP inlier threshold, px")
      ->capture_default_str();
  cmd->add_option("--min-inliers", o.pose.min_inliers, "inliers a pose needs")
      ->capture_default_str();
  cmd->add_option("--seed", o.pose.seed, "RANSAC seed")->capture_default_str();
  cmd->add_option("--pose-refinement", o.pose_refinement,
                  "after PnP: views (the pose refined on its inliers and on the map images' "
                  "cameras through 2D-2D pairs), none, or auto (views for a map of given "
                  "poses, rcm sfm --poses)")
      ->check(CLI::IsMember({"auto", "views", "none"}))
      ->capture_default_str();
  cmd->add_option("--view-pairs", o.view_pairs,
                  "the 2D-2D pairs of --pose-refinement views: correspondences (the matches "
                  "with a 3-D point) or matches (every match)")
      ->check(CLI::IsMember({"correspondences", "matches"}))
      ->capture_default_str();
  cmd->add_option("--refinement-max-error", o.view_refinement.max_error,
                  "px: with --pose-refinement views, the epipolar distance a 2D-2D pair may "
                  "have")
      ->capture_default_str();
  AddImageSetMatcherFlags(cmd, &o.matcher, &c->resize);
  cmd->get_option("--resize")->description(
      "the long side the photos are matched at, none (their own size), or auto: " +
      std::to_string(kRcmLocalizeLongSide) + " for rcm and rcm-lite (their query points are "
      "aligned at full size afterwards, --refine), none for the others");
  cmd->add_option("--cache-images", o.cache_images, "images whose matcher results are kept")
      ->capture_default_str();
  cmd->add_option("--threads", c->threads, "matcher threads (0: one per CPU)")
      ->capture_default_str();
  cmd->add_flag("--retry-full-size,!--no-retry-full-size", o.retry_full_size,
                "a query whose pose fails at a smaller --resize is matched again at its "
                "photos' own size")
      ->capture_default_str();
  cmd->add_option("--retry-images", o.retry_images,
                  "the full-size retry matches this many of the query's map images, nearest "
                  "first")
      ->capture_default_str();
  cmd->add_flag("--resume", o.resume, "continue a run from its log (same settings)");
  cmd->add_flag("--overwrite", o.overwrite, "replace the results file and its log");
  cmd->callback([c] { RunLocalizeCommand(*c); });
}

void AddEvalLocalizeCommand(CLI::App& eval) {
  auto o = std::make_shared<EvalLocalizeOptions>();
  CLI::App* cmd = eval.add_subcommand(
      "localize", "Localised queries (rcm localize's results) against ground-truth cameras: "
                  "recall at (0.25 m, 2 deg) / (0.5 m, 5 deg) / (1 m, 10 deg) and (1 cm, 1 deg) "
                  "/ (5 cm, 2 deg) / (10 cm, 5 deg), median errors");
  cmd->add_option("results", o->results, "results file (NAME QW QX QY QZ TX TY TZ)")->required();
  cmd->add_option("ground_truth", o->ground_truth,
                  "ground-truth cameras file (NAME W H FX FY CX CY QW QX QY QZ TX TY TZ) or a "
                  "COLMAP text model")
      ->required();
  cmd->add_option("--map", o->map,
                  "a reconstructed map (rcm sfm output): align its cameras to the ground truth "
                  "first; leave out for a map built from the known poses");
  cmd->add_option("--json", o->json, "write the figures as JSON");
  cmd->add_option("--label", o->label, "row name in the table")->capture_default_str();
  cmd->callback([o] { RunEvalLocalize(*o); });
}

void AddEvalRetrievalCommand(CLI::App& eval) {
  auto o = std::make_shared<EvalRetrievalOptions>();
  CLI::App* cmd = eval.add_subcommand(
      "retrieval", "rcm localize's retrieval on a scene with known cameras: each photo the "
                   "query against the others, the recall of its nearest views by pose among "
                   "the K retrieved");
  cmd->add_option("cameras", o->cameras,
                  "cameras file (NAME W H FX FY CX CY QW QX QY QZ TX TY TZ)")
      ->required();
  cmd->add_option("--images", o->images, "the photos' folder")->required();
  cmd->add_option("--descriptor", o->evaluation.retrieval.descriptor, "vlad or tiny")
      ->check(CLI::IsMember({"vlad", "tiny"}))
      ->capture_default_str();
  cmd->add_option("--neighbours", o->evaluation.neighbours,
                  "the nearest views by optical axis each query should find")
      ->capture_default_str();
  cmd->add_option("--k", o->evaluation.ks, "the K to report")->delimiter(',');
  cmd->add_option("--json", o->json, "write the figures as JSON");
  cmd->callback([o] { RunEvalRetrieval(*o); });
}

}  // namespace rcm
