// `rcm sfm IMAGES --output DIR`: photos to a COLMAP reconstruction
// (rcm/sfm/reconstruction.h), and `rcm eval sfm DIR CAMERAS` against
// ground-truth cameras (rcm/sfm/sfm_evaluation.h).
#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>
#include <iomanip>
#include <memory>
#include <string>

#include "rcm/eval/report.h"
#include "rcm/io/image.h"
#include "rcm/sfm/reconstruction.h"
#include "rcm/sfm/sfm_evaluation.h"
#include "rcm/util/check.h"
#include "rcm/util/cpus.h"
#include "tools/commands.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

struct SfmCommandOptions {
  SfmOptions sfm;
  std::string tracks = "snap";
  bool camera_per_image = false;
  std::string resize = "none";
};

void RunSfmCommand(SfmCommandOptions c) {
  SfmOptions& o = c.sfm;
  o.tracks.merging = ParseTrackMerging(c.tracks);
  o.single_camera = !c.camera_per_image;
  o.matcher.resize_long_side = ParseResize(c.resize);
  o.progress = &std::cerr;
  const SfmResult r = RunSfm(o);
  std::cout << "images: " << r.images.size() << " used, " << r.skipped.size() << " skipped\n";
  for (const auto& s : r.skipped) std::cout << "  skipped " << s << "\n";
  if (o.method == "colmap-sift") {
    std::cout << "pairs: " << r.pairs << " (matched by COLMAP";
  } else {
    std::cout << "pairs: " << r.pairs << " (" << r.pairs_matched << " matched, " << r.pairs_resumed
              << " from an earlier run";
  }
  if (r.pairs_matched > 0) {
    std::cout << ", " << std::fixed << std::setprecision(2)
              << r.pairs_matched / std::max(r.matching_seconds, 1e-9) << " pairs/s";
  }
  std::cout << ")\n";
  if (r.pairs_matched > 0) {
    std::cout << "per-image work: " << r.extractions << " extractions for " << r.images.size()
              << " images";
    if (r.zoomed > 0) std::cout << "; " << r.zoomed << " pairs zoomed (overlap zoom kept)";
    std::cout << "\n";
  }
  if (!r.track_reports.empty()) {
    std::cout << "tracks (before verification):\n  merging    matches   kept    tracks  mean length\n";
    for (const auto& t : r.track_reports) {
      std::cout << "  " << std::left << std::setw(9) << TrackMergingName(t.merging) << std::right
                << std::setw(9) << t.raw_matches << std::setw(7) << std::fixed
                << std::setprecision(1)
                << (t.raw_matches ? 100.0 * t.kept_matches / t.raw_matches : 0.0) << "%"
                << std::setw(9) << t.tracks << std::setw(13) << std::setprecision(3)
                << t.track_length_mean << (t.merging == o.tracks.merging ? "   (used)" : "")
                << "\n";
    }
  }
  std::cout << "verified matches: " << r.verified_matches << "\n"
            << (o.poses.empty() ? "registered: " : "known cameras: ") << r.registered << " of "
            << r.images.size() << " images (" << r.models << " model"
            << (r.models == 1 ? "" : "s") << ")\n"
            << "model: " << r.model_dir.string() << "\n";
}

struct EvalSfmOptions {
  std::string model, cameras, json, picture, label = "model";
};

void RunEvalSfm(const EvalSfmOptions& o) {
  auto check_folder = [](const std::string& path, const char* flag) {
    const auto dir = fs::path(path).parent_path();
    RCM_CHECK(path.empty() || dir.empty() || fs::is_directory(dir), "cannot write ", flag, " ",
              path, ": folder ", dir.string(), " does not exist");
  };
  check_folder(o.json, "--json");
  check_folder(o.picture, "--picture");
  const SfmEvaluation e = EvaluateSfm(o.model, o.cameras);
  std::cout << SfmTable(o.label, e);
  if (!e.unregistered.empty()) {
    std::cout << "not registered:";
    for (const auto& n : e.unregistered) std::cout << " " << n;
    std::cout << "\n";
  }
  if (!o.json.empty()) {
    WriteJsonFile(o.json, ToJson(e));
    std::cout << "wrote " << o.json << "\n";
  }
  if (!o.picture.empty()) {
    WriteImage(o.picture, DrawSfmTopView(e, o.label));
    std::cout << "wrote " << o.picture << "\n";
  }
}

}  // namespace

void AddSfmCommand(CLI::App& app) {
  auto c = std::make_shared<SfmCommandOptions>();
  SfmOptions& o = c->sfm;
  CLI::App* cmd = app.add_subcommand(
      "sfm", "Photos to a COLMAP reconstruction: match pairs, build tracks, COLMAP's "
             "verification and mapper; the model in OUTPUT/sparse (text)");
  cmd->add_option("images", o.images, "Folder of photos (searched recursively)")->required();
  cmd->add_option("--output", o.output, "Output folder")->required();
  cmd->add_option("--method", o.method,
                  "rcm, rcm-lite, sift, orb, akaze, alike-n, alike-l, or colmap-sift")
      ->capture_default_str();
  cmd->add_option("--pairs", o.pairs, "exhaustive, sequential:K, or a pairs file (name0 name1)")
      ->capture_default_str();
  cmd->add_option("--tracks", c->tracks, "keypoint merging across pairs: none, quantize, snap")
      ->capture_default_str();
  cmd->add_option("--snap-radius", o.tracks.snap_radius, "px")->capture_default_str();
  cmd->add_option("--merge-radius", o.tracks.merge_radius, "px")->capture_default_str();
  cmd->add_option("--camera", o.camera,
                  "known intrinsics in px, kept fixed: f, fx,fy or fx,fy,cx,cy (default: EXIF, else 1.2 x long side, refined)");
  cmd->add_option("--poses", o.poses,
                  "known cameras (a cameras file NAME W H FX FY CX CY QW QX QY QZ TX TY TZ, or a "
                  "COLMAP text model with pinhole cameras): only the points are triangulated "
                  "(colmap point_triangulator), in the cameras' frame");
  cmd->add_flag("--camera-per-image", c->camera_per_image, "one camera per image (default: shared)");
  AddImageSetMatcherFlags(cmd, &o.matcher, &c->resize);
  cmd->add_option("--cache-images", o.cache_images, "images whose extractor results are kept")
      ->capture_default_str();
  cmd->add_option("--threads", o.threads, "threads for COLMAP and the matcher (0: defaults)")
      ->capture_default_str();
  cmd->add_option("--colmap", o.colmap, "COLMAP executable")->capture_default_str();
  cmd->add_flag("--resume", o.resume, "continue an interrupted run in --output (same settings)");
  cmd->add_flag("--overwrite", o.overwrite, "replace what rcm sfm wrote in --output");
  cmd->callback([c] {
    // 0: COLMAP's own default (all CPUs), and one matcher thread per CPU.
    c->sfm.matcher.threads = ThreadsOrAllCpus(c->sfm.threads);
    RunSfmCommand(*c);
  });
}

void AddEvalSfmCommand(CLI::App& eval) {
  auto o = std::make_shared<EvalSfmOptions>();
  CLI::App* cmd = eval.add_subcommand(
      "sfm", "A reconstruction (OUTPUT of rcm sfm, or a COLMAP text model) against ground-truth "
             "cameras (NAME W H FX FY CX CY QW QX QY QZ TX TY TZ): similarity alignment of the "
             "camera centres, position and rotation errors");
  cmd->add_option("model", o->model, "rcm sfm output folder, or a folder of cameras/images/points3D.txt")
      ->required();
  cmd->add_option("cameras", o->cameras, "ground-truth cameras file")->required();
  cmd->add_option("--json", o->json, "write the figures as JSON");
  cmd->add_option("--picture", o->picture, "write a top view (PNG)");
  cmd->add_option("--label", o->label, "row name in the table")->capture_default_str();
  cmd->callback([o] { RunEvalSfm(*o); });
}

}  // namespace rcm
