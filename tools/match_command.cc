// `rcm match IMG0 IMG1`: matches two images with RCM, RCM-Lite or a classical
// baseline, prints a one-line summary, and optionally writes the matches
// (--output, .txt or .json, see rcm/matching/match_io.h) and a picture (--viz).
#include <CLI/CLI.hpp>
#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "rcm/io/image.h"
#include "rcm/matching/draw_matches.h"
#include "rcm/matching/match_geometry.h"
#include "rcm/matching/match_io.h"
#include "rcm/matching/matcher.h"
#include "rcm/matching/scale_search.h"
#include "rcm/model/model_metadata.h"
#include "rcm/sfm/hloc_export.h"
#include "rcm/sfm/pair_matching.h"
#include "rcm/util/check.h"
#include "rcm/util/cpus.h"
#include "rcm/util/parse.h"
#include "tools/commands.h"

namespace rcm {

void AddMatchThresholdOption(CLI::App* cmd, std::optional<float>* threshold) {
  cmd->add_option_function<float>(
         "--match-threshold", [threshold](float p) { *threshold = p; },
         "RCM: coarse match probability threshold (default: the weights' calibrated value, "
         "else the paper's 0.2)")
      ->check(CLI::Range(0.0f, 1.0f));
}

void AddMaxFineStdOption(CLI::App* cmd, std::optional<float>* max_fine_std) {
  cmd->add_option_function<float>(
         "--max-fine-std", [max_fine_std](float s) { *max_fine_std = s; },
         "RCM: drop matches whose fine heatmap std exceeds this, in half-widths of the fine "
         "window (default: the weights' calibrated bound, else 0; 0 keeps every match; 0.75 "
         "trades half the matches for pixel accuracy)")
      ->check(CLI::NonNegativeNumber);
}

void AddSourceOffsetOption(CLI::App* cmd, std::optional<std::array<float, 2>>* source_offset) {
  cmd->add_option_function<std::string>(
      "--source-offset",
      [source_offset](const std::string& v) {
        if (v == "none") {
          *source_offset = std::array<float, 2>{0.f, 0.f};
          return;
        }
        *source_offset = ParseSourceOffset(v);
        if (!*source_offset) {
          RCM_THROW("--source-offset takes EVEN,ODD (two numbers in [-1, 1], pixels) or 'none', ",
                    "got '", v, "'");
        }
      },
      "RCM: move each source point by EVEN or ODD px, x and y alike, by the parity of its "
      "pixel: where the fine stage's estimate belongs (default: the weights' calibrated "
      "offset, else none; none: the points as detected)");
}

void AddScaleSearchOption(CLI::App* cmd, MatcherOptions* matcher) {
  cmd->add_option_function<std::string>(
      "--scale-search",
      [matcher](const std::string& v) { matcher->scale_search = ParseScaleFactors(v); },
      "Match again with the larger-scale image shrunk by each factor (e.g. 2,4; RCM: its "
      "source image) and keep the pass with the most epipolar inliers, or 'none' (default: "
      "none; one more match per factor)");
  cmd->add_option("--scale-search-below", matcher->scale_search_below,
                  "With --scale-search: search only when the plain pass keeps fewer matches "
                  "than this (0: always)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  AddZoomGapOption(cmd, matcher);
  AddEpipolarBandOption(cmd, matcher);
  AddPeakRatioOption(cmd, matcher);
  AddRotationSearchOption(cmd, matcher);
}

void AddRotationSearchOption(CLI::App* cmd, MatcherOptions* matcher) {
  cmd->add_option_function<int>(
         "--rotation-search-below", [matcher](int n) { matcher->rotation_search_below = n; },
         "When the plain pass has fewer epipolar inliers than this, match again with image 1 "
         "turned by 90, 180 and 270 degrees and keep the turn with the most inliers if it has "
         "at least as many as this and more than 1.5x the plain pass's (photos taken sideways or upside down; up to 4x the "
         "time on such pairs; default: the weights' setting, else 0 = off)")
      ->check(CLI::NonNegativeNumber);
}

void AddEpipolarBandOption(CLI::App* cmd, MatcherOptions* matcher) {
  cmd->add_option_function<float>(
         "--epipolar-band", [matcher](float b) { matcher->epipolar_band = b; },
         "RCM: a second pass along the first pass's epipolar geometry: each source keypoint "
         "assigned again among the target cells within this many network pixels of its "
         "epipolar line (default: the weights' setting, else off; 0: off)")
      ->check(CLI::NonNegativeNumber);
}

void AddPeakRatioOption(CLI::App* cmd, MatcherOptions* matcher) {
  cmd->add_option_function<float>(
         "--peak-ratio", [matcher](float r) { matcher->peak_ratio = r; },
         "RCM: the assignment's ratio test: drop a match when a target cell more than one cell "
         "from its best holds more than this share of the best's probability (default: the "
         "weights' setting, else 1 = off)")
      ->check(CLI::Range(0.0, 1.0));
}

void AddZoomGapOption(CLI::App* cmd, MatcherOptions* matcher) {
  cmd->add_option_function<float>(
         "--zoom-gap", [matcher](float g) { matcher->zoom_gap = g; },
         "Overlap zoom: when the first pass's inliers show the source at this many times the "
         "target's scale or more, match again with the target cropped to them and enlarged, "
         "and keep that pass if it holds (default: the weights' setting, else off; 0: off)")
      ->check(CLI::NonNegativeNumber);
}

void AddPrecisionOption(CLI::App* cmd, Precision* precision) {
  cmd->add_option_function<std::string>(
         "--precision", [precision](const std::string& p) { *precision = ParsePrecision(p); },
         "RCM: fp32 (default; the authors' numerics) or bf16 (convolutions and attention "
         "products in bfloat16; CPU only, about 2x faster with AVX-512 BF16)")
      ->check(CLI::IsMember({"fp32", "bf16"}));
}

void AddImageSetMatcherFlags(CLI::App* cmd, MatcherOptions* matcher, std::string* resize) {
  cmd->add_option("--weights", matcher->weights,
                  "RCM or ALIKE weights (default: the shipped model; ALIKE: "
                  "$RCM_SHARED_DIR/pretrained/alike-{n,l}.safetensors)");
  cmd->add_option("--resize", *resize, "matcher resize of the long side, or none")
      ->capture_default_str();
  cmd->add_option("--max-keypoints", matcher->max_keypoints, "RCM: source keypoints")
      ->capture_default_str();
  AddMatchThresholdOption(cmd, &matcher->match_threshold);
  AddMaxFineStdOption(cmd, &matcher->max_fine_std);
  AddSourceOffsetOption(cmd, &matcher->source_offset);
  AddPrecisionOption(cmd, &matcher->precision);
  AddZoomGapOption(cmd, matcher);
  AddEpipolarBandOption(cmd, matcher);
  AddPeakRatioOption(cmd, matcher);
  cmd->add_option("--max-features", matcher->max_features, "SIFT/ORB/ALIKE: features per image")
      ->capture_default_str();
}

int ParseResize(const std::string& value) {
  if (value == "none") return 0;
  const std::optional<long long> n = ParseWholeNumber(value);
  if (!n || *n <= 0 || *n > std::numeric_limits<int>::max()) {
    RCM_THROW("--resize takes a long side in pixels or 'none', got '", value, "'");
  }
  return static_cast<int>(*n);
}

namespace {

struct MatchCommandOptions {
  std::string image0;
  std::string image1;
  // --pairs: a list of pairs instead of image0 image1.
  std::string pairs;
  std::string images;
  std::string output_dir;
  std::string format = "txt";
  bool resume = false;
  bool overwrite = false;
  bool hloc = false;
  int cache_images = 16;
  std::string method = "rcm";
  std::string resize = "none";
  std::string output;
  std::string viz;
  // What --viz's inliers are of: homography, fundamental, or none (colours by confidence).
  std::string viz_model = "fundamental";
  double viz_threshold = 3.0;
  MatcherOptions matcher;
};


// Fails before the (possibly slow) matching when an output cannot be written.
void CheckOutput(const std::string& path, const char* flag, const MatchCommandOptions& o) {
  if (path.empty()) return;
  CheckOutputIsNotInput(path, {o.image0, o.image1}, flag);
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  std::error_code ec;
  if (!dir.empty() && !std::filesystem::is_directory(dir, ec)) {
    RCM_THROW("cannot write ", flag, " ", path, ": folder ", dir.string(), " does not exist");
  }
}

// `rcm match --pairs PAIRS --images DIR --output-dir D`: every pair of the
// list through one matcher (rcm/sfm/pair_matching.h).
void RunMatchPairs(const MatchCommandOptions& o) {
  RCM_CHECK(o.image0.empty() && o.image1.empty(), "give either two images or --pairs, not both");
  RCM_CHECK(!o.images.empty() && !o.output_dir.empty(),
            "--pairs needs --images DIR (the names' folder) and --output-dir DIR");
  RCM_CHECK(o.output.empty() && o.viz.empty(),
            "--output and --viz are for one pair; with --pairs the files go to --output-dir");
  PairMatchingOptions p;
  p.matcher.matcher = o.matcher;
  p.matcher.cache_images = o.cache_images;
  p.images = o.images;
  p.output_dir = o.output_dir;
  p.extension = "." + o.format;
  p.resume = o.resume;
  p.overwrite = o.overwrite;
  p.progress = &std::cerr;
  const PairMatchingResult r = MatchPairsFile(o.pairs, p);
  char summary[256];
  std::snprintf(summary, sizeof(summary),
                "%d pairs: %d matched (%.2f s/pair), %d kept from the earlier run, %d failed",
                r.pairs, r.matched, r.matched > 0 ? r.seconds / r.matched : 0.0, r.resumed,
                r.failed);
  std::cout << summary << "; match files in " << o.output_dir << std::endl;
  if (o.hloc) {
    HlocExportOptions h;
    h.pairs_file = o.pairs;
    h.match_dir = o.output_dir;
    h.extension = "." + o.format;
    h.features_path = (std::filesystem::path(o.output_dir) / "features.h5").string();
    h.matches_path = (std::filesystem::path(o.output_dir) / "matches.h5").string();
    const HlocExportResult e = ExportHloc(h);
    std::cout << "hloc: " << h.features_path << " (" << e.images << " images, " << e.keypoints
              << " keypoints), " << h.matches_path << " (" << e.pairs << " pairs, " << e.matches
              << " of " << e.raw_matches << " matches one-to-one per pair)";
    if (e.missing > 0) std::cout << "; " << e.missing << " failed pairs left out";
    std::cout << std::endl;
  }
  RCM_CHECK(r.failed == 0, r.failed, " line(s) of ", o.pairs, " failed, listed in ",
            (std::filesystem::path(o.output_dir) / "failed.txt").string(),
            "; the other pairs were matched");
}

void RunMatch(MatchCommandOptions o) {
  o.matcher.method = ParseMatcherMethod(o.method);
  o.matcher.resize_long_side = ParseResize(o.resize);
  o.matcher.threads = ThreadsOrAllCpus(o.matcher.threads);
  o.matcher.Check();
  RCM_CHECK(o.pairs.empty() || o.matcher.scale_search.empty(),
            "--scale-search matches two images; it does not apply to --pairs yet");
  RCM_CHECK(o.pairs.empty() || !o.matcher.rotation_search_below ||
                *o.matcher.rotation_search_below == 0,
            "--rotation-search-below matches two images; it does not apply to --pairs yet");
  RCM_CHECK(o.pairs.empty() || IsRcm(o.matcher.method) || !o.matcher.zoom_gap ||
                *o.matcher.zoom_gap == 0.f,
            "--zoom-gap with --pairs runs with rcm and rcm-lite only, not ", o.method);
  if (!o.pairs.empty()) return RunMatchPairs(o);
  RCM_CHECK(!o.image0.empty() && !o.image1.empty(),
            "give two images (rcm match IMAGE0 IMAGE1) or a pairs list (--pairs FILE)");
  RCM_CHECK(o.images.empty() && o.output_dir.empty() && !o.resume && !o.overwrite && !o.hloc,
            "--images, --output-dir, --resume, --overwrite and --hloc go with --pairs");
  CheckOutput(o.output, "--output", o);
  CheckOutput(o.viz, "--viz", o);
  cv::setNumThreads(o.matcher.threads);

  const cv::Mat image0 = ReadImageForMethod(o.image0, o.matcher.method);
  const cv::Mat image1 = ReadImageForMethod(o.image1, o.matcher.method);
  std::unique_ptr<Matcher> matcher = CreateMatcher(o.matcher);

  const auto start = std::chrono::steady_clock::now();
  const Matches matches = matcher->Match(image0, image1);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  char summary[256];
  std::snprintf(summary, sizeof(summary),
                "%s: %zu matches, %zu source keypoints, %.3f s, switched: %s",
                matcher->Name().c_str(), matches.size(), matches.source_keypoints.size(), seconds,
                matches.switched ? "yes" : "no");
  std::cout << summary;
  // The overlap zoom's second pass was kept (--zoom-gap; the shipped model's default).
  if (matches.zoom != 1.0) std::cout << ", zoomed: " << std::setprecision(3) << matches.zoom << "x";
  // The rotation search kept a turn of image 1 (--rotation-search-below).
  if (matches.quarter_turns != 0) {
    std::cout << ", image 1 turned " << 90 * matches.quarter_turns << " degrees counter-clockwise";
  }
  std::cout << std::endl;

  if (!o.output.empty()) {
    MatchFileInfo info;
    info.method = matcher->Name();
    info.image0 = o.image0;
    info.image1 = o.image1;
    info.size0 = {image0.cols, image0.rows};
    info.size1 = {image1.cols, image1.rows};
    WriteMatches(o.output, matches, info);
    std::cout << "wrote " << o.output << std::endl;
  }
  if (!o.viz.empty()) {
    DrawMatchesOptions draw;
    draw.title = matcher->Name();
    // --viz-model none: no inliers, the matches coloured by confidence.
    draw.inliers =
        FitMatchModel(matches, *FindGeometryModel(o.viz_model), o.viz_threshold).inliers;
    if (!draw.inliers.empty()) {
      std::ostringstream model;
      model << o.viz_model << ", " << o.viz_threshold << " px";
      draw.inlier_model = model.str();
      draw.max_lines = 150;  // a legible sample of the inliers' lines
    }
    const cv::Mat picture =
        DrawMatches(ReadColorImage(o.image0), ReadColorImage(o.image1), matches, draw);
    WriteImage(o.viz, picture);
    std::cout << "wrote " << o.viz << std::endl;
  }
}

}  // namespace

void AddMatchCommand(CLI::App& app) {
  auto o = std::make_shared<MatchCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "match",
      "Match two images and print a summary, or a list of pairs (--pairs) into one "
      "match file per pair");
  cmd->add_option("image0", o->image0, "First image");
  cmd->add_option("image1", o->image1, "Second image");
  cmd->add_option("--method", o->method, "Matcher")
      ->check(CLI::IsMember({"rcm", "rcm-lite", "sift", "orb", "akaze", "alike-n", "alike-l"}))
      ->capture_default_str();
  cmd->add_option("--weights", o->matcher.weights,
                  "RCM or ALIKE weights (safetensors); default: models/rcm.safetensors or "
                  "models/rcm_lite.safetensors, $RCM_SHARED_DIR/pretrained/alike-{n,l}.safetensors");
  cmd->add_option("--max-keypoints", o->matcher.max_keypoints, "RCM: source keypoints kept")
      ->capture_default_str();
  AddMatchThresholdOption(cmd, &o->matcher.match_threshold);
  AddMaxFineStdOption(cmd, &o->matcher.max_fine_std);
  AddSourceOffsetOption(cmd, &o->matcher.source_offset);
  AddPrecisionOption(cmd, &o->matcher.precision);
  AddScaleSearchOption(cmd, &o->matcher);
  cmd->add_option("--resize", o->resize,
                  "Resize so the long side has this many pixels, or 'none' (matches are "
                  "reported in the given images' pixels)")
      ->capture_default_str();
  cmd->add_option("--threads", o->matcher.threads, "CPU threads (0: one per CPU available)")
      ->capture_default_str();
  cmd->add_option("--device", o->matcher.device, "RCM/ALIKE: cpu, cuda or cuda:N")
      ->capture_default_str();
  cmd->add_option("--max-features", o->matcher.max_features, "SIFT/ORB/ALIKE: features per image")
      ->capture_default_str();
  cmd->add_option("--ratio", o->matcher.ratio, "SIFT/ORB/AKAZE: Lowe's ratio test threshold")
      ->capture_default_str();
  cmd->add_option("--output", o->output,
                  "Write the matches: FILE.json, or text (x0 y0 x1 y1 confidence per line)");
  cmd->add_option("--viz", o->viz,
                  "Write a picture of the matches (FILE.png): --viz-model's RANSAC inliers as "
                  "green lines, the other matches as red points");
  cmd->add_option("--viz-model", o->viz_model,
                  "--viz: the inliers of a homography (planar scenes), a fundamental matrix "
                  "(any scene), or none (every match, coloured by confidence)")
      ->check(CLI::IsMember({"homography", "fundamental", "none"}))
      ->capture_default_str();
  cmd->add_option("--viz-threshold", o->viz_threshold, "--viz: RANSAC's inlier threshold, px")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--pairs", o->pairs,
                  "Match the pairs listed in this file instead (hloc's format: 'name0 name1' "
                  "per line, names relative to --images), one match file per pair in "
                  "--output-dir; a bad line or image fails only its pair (listed in "
                  "failed.txt)");
  cmd->add_option("--images", o->images, "--pairs: the folder of the images");
  cmd->add_option("--output-dir", o->output_dir,
                  "--pairs: the folder of the match files (NAME0__NAME1.txt), created");
  cmd->add_option("--format", o->format, "--pairs: match file format")
      ->check(CLI::IsMember({"txt", "json"}))
      ->capture_default_str();
  cmd->add_flag("--resume", o->resume,
                "--pairs: continue the run in --output-dir, keeping its finished files");
  cmd->add_flag("--overwrite", o->overwrite,
                "--pairs: replace the match files of the run in --output-dir");
  cmd->add_flag("--hloc", o->hloc,
                "--pairs: also write hloc's features.h5 and matches.h5 into --output-dir "
                "(per-image keypoints merged across pairs within 1.5 px; rcm/sfm/hloc_export.h)");
  cmd->add_option("--cache-images", o->cache_images,
                  "--pairs: images whose per-image results are kept in memory")
      ->capture_default_str();
  cmd->callback([o] { RunMatch(*o); });
}

}  // namespace rcm
