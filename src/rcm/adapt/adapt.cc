#include "rcm/adapt/adapt.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <sstream>

#include <torch/torch.h>

#include "rcm/eval/evaluation.h"
#include "rcm/eval/report.h"
#include "rcm/io/safetensors_metadata.h"
#include "rcm/localization/localization_map.h"
#include "rcm/localization/localizer.h"
#include "rcm/localization/query_list.h"
#include "rcm/model/extractor_base.h"
#include "rcm/model/rcm_model.h"
#include "rcm/packs/photo_folder_pack.h"
#include "rcm/reconstruction/reconstruction_pairs.h"
#include "rcm/sfm/image_folder.h"
#include "rcm/sfm/reconstruction.h"
#include "rcm/train/checkpoint.h"
#include "rcm/train/depth_pairs.h"
#include "rcm/train/homography_pairs.h"
#include "rcm/train/mixed_pairs.h"
#include "rcm/train/photo_pack.h"
#include "rcm/train/trainer.h"
#include "rcm/train/weight_interpolation.h"
#include "rcm/util/check.h"
#include "rcm/util/text_file.h"

namespace rcm {

namespace fs = std::filesystem;

void AdaptOptions::Check() const {
  RCM_CHECK(!map.empty(), "rcm adapt: no map given");
  RCM_CHECK(method == "rcm" || method == "rcm-lite", "rcm adapt takes method rcm or rcm-lite, got '",
            method, "'");
  RCM_CHECK(std::isfinite(minutes) && minutes > 0, "rcm adapt: --minutes must be > 0, got ",
            minutes);
  RCM_CHECK(alpha > 0 && alpha <= 1, "rcm adapt: --alpha must be in (0, 1], got ", alpha);
  RCM_CHECK(rule == "localize" || rule == "pairs", "rcm adapt: --rule must be localize or pairs, got '",
            rule, "'");
  localization_rule.Check();
  RCM_CHECK(min_held_queries >= 1, "rcm adapt: min_held_queries must be >= 1, got ",
            min_held_queries);
  RCM_CHECK(std::isfinite(min_auc10_gain), "rcm adapt: min_auc10_gain must be finite");
  RCM_CHECK(min_judging_pairs >= 1, "rcm adapt: min_judging_pairs must be >= 1, got ",
            min_judging_pairs);
  RCM_CHECK(seeds >= 1, "rcm adapt: --seeds must be >= 1, got ", seeds);
  RCM_CHECK(judge_long_side >= 0, "rcm adapt: --judge-long-side must be >= 0, got ",
            judge_long_side);
  split.Check();
}

namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// The shipped recipe's fine-tuning settings (scripts/gpu_recipe.sh: pairs13's
// flags), with a shorter warm-up for a run of a few hundred steps. The
// schedule's length stays the recipe's 1100 steps, so that the time budget,
// not the schedule, ends the run at nearly the peak rate, as measured.
TrainerOptions RecipeOptions(Variant variant, const std::string& init, double seconds,
                             const fs::path& output) {
  TrainerOptions t;
  t.variant = variant;
  t.init_weights = init;
  // The shipped models were trained with MagicPoint's encoder and detector
  // frozen and the descriptor head training (--init-extractor MagicPoint);
  // the same parts frozen here by name, so that MagicPoint is not needed.
  t.freeze_extractor = false;
  for (const std::string& m : kBaseEncoderDetectorModules) {
    t.frozen_prefixes.push_back("extractor." + m);
  }
  t.steps = 1100;
  t.batch_size = 1;
  t.lr = 5e-5;
  t.warmup_steps = 10;
  t.final_lr_ratio = 0.2;
  t.seed = 41;
  t.max_keypoints = 512;
  t.pad_keypoints_to = 512;
  t.loss.coarse_log_unclamped = true;
  t.precision = Precision::kBFloat16;
  t.max_seconds = seconds;
  t.checkpoint_every = 0;
  t.keep_checkpoints = 1;
  t.validate_every = 0;
  t.output_dir = output.string();
  t.force = true;
  t.progress_every = 25;
  return t;
}

// The map's image called `name`; throws rcm::Error when it has none.
const ColmapImage& ImageNamed(const ColmapModel& model, const std::string& name) {
  const auto im = std::find_if(model.images.begin(), model.images.end(),
                               [&](const ColmapImage& i) { return i.name == name; });
  RCM_CHECK(im != model.images.end(), "image ", name, " is not in the map");
  return *im;
}

// The cameras file (NAME W H FX FY CX CY QW QX QY QZ TX TY TZ, COLMAP's pixel
// convention) of `names` in the map, for rcm sfm --poses.
void WriteCamerasFile(const fs::path& path, const ColmapModel& model,
                      const std::vector<std::string>& names) {
  std::ostringstream out;
  out.precision(17);
  const ReconstructionPairOptions camera_checks;
  for (const std::string& name : names) {
    const ColmapImage& im = ImageNamed(model, name);
    const PinholeCamera c =
        PinholeFromColmap(im.camera_id, model.cameras.at(im.camera_id), camera_checks);
    const std::array<double, 4> q = RotationToQuaternion(im.pose.R);
    // PinholeFromColmap gives rcm's pixels (centre of the top-left pixel at 0).
    out << name << ' ' << c.width << ' ' << c.height << ' ' << c.fx << ' ' << c.fy << ' '
        << c.cx + 0.5 << ' ' << c.cy + 0.5;
    for (double v : q) out << ' ' << v;
    for (double v : im.pose.t) out << ' ' << v;
    out << '\n';
  }
  WriteTextFileAtomically(path, out.str());
}

// The supervising photos as a folder of links into the map's image folder,
// with the map's names, for rcm sfm and rcm pack.
void LinkViews(const fs::path& views, const fs::path& images, const std::vector<std::string>& names) {
  for (const std::string& name : names) {
    const fs::path link = views / name;
    fs::create_directories(link.parent_path());
    fs::create_symlink(fs::absolute(images / name), link);
  }
}

std::string Figures(const PoseSummary& s) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1) << "AUC@5/10/20 " << s.auc[0] << " / " << s.auc[1]
      << " / " << s.auc[2] << ", precision " << s.precision << " %, " << std::setprecision(0)
      << s.matches << " matches";
  return out.str();
}

// "7 of 13 placed, median position 0.31 spacings, 0.42 deg"
std::string Figures(const LocalizationEvaluation& e, double spacing) {
  std::ostringstream out;
  out << std::lround(e.recall.at(0) * e.queries) << " of " << e.queries << " placed (" << e.localized << " localised), median "
      << "position " << std::setprecision(3) << e.position_error_median_m / spacing
      << " spacings, rotation " << e.rotation_error_median_deg << " deg";
  return out.str();
}

}  // namespace

AdaptResult AdaptToMap(const AdaptOptions& options) {
  const auto start_time = Clock::now();
  AdaptOptions o = options;
  o.Check();
  std::ostream* log = o.progress;
  const MatcherMethod method = ParseMatcherMethod(o.method);
  if (o.weights.empty()) o.weights = DefaultWeightsPath(method);
  std::error_code ec;
  RCM_CHECK(fs::exists(o.weights, ec), "weights file ", o.weights, " does not exist");
  RCM_CHECK(o.photos.empty() || fs::exists(o.photos, ec), "photo pack ", o.photos,
            " does not exist");
  const fs::path model_dir = FindColmapTextModel(o.map);
  const std::string images = MapImageFolder(o.map, o.map_images);
  RCM_CHECK(fs::is_directory(images, ec), "map image folder ", images, " does not exist");
  const ColmapModel model = ReadColmapTextModel(model_dir);
  const MapSplit split = SplitMap(model, o.split);
  const bool by_localization = o.rule == "localize";
  const double spacing = by_localization ? MapCameraSpacing(model) : 0;
  for (const auto* names : {&split.supervising, &split.held}) {
    for (const std::string& name : *names) {
      RCM_CHECK(fs::exists(fs::path(images) / name, ec), "map image ", name, " is not in ",
                images);
    }
  }
  const fs::path work = fs::path(o.map) / "adapt";
  const fs::path kept_path = AdaptedWeightsPath(o.map, o.method);
  if (!o.force) {
    RCM_CHECK(!fs::exists(work, ec), work.string(),
              " exists (an earlier rcm adapt run); pass --force to run again (its weights, "
              "if kept, are replaced by this run's verdict)");
    RCM_CHECK(!fs::exists(kept_path, ec), kept_path.string(),
              " exists (kept by an earlier rcm adapt run); pass --force to run again");
  }
  const RcmModel start = LoadRcmModel(o.weights);
  RCM_CHECK(VariantName(start->config.variant) == o.method, "weights ", o.weights, " hold ",
            VariantName(start->config.variant), " weights, not ", o.method);

  // Everything is checked: the work folder may change.
  fs::remove_all(work, ec);
  fs::create_directories(work);
  AdaptResult r;
  r.start_weights = o.weights;
  r.supervising = split.supervising;
  r.held = split.held;
  r.judging_pairs = static_cast<int>(split.judging.size());
  r.rule = o.rule;
  r.spacing = spacing;
  r.report = work / "report.json";
  const fs::path judging_file = work / "judging_pairs.txt";
  if (!by_localization && !split.judging.empty()) WritePosePairs(judging_file, split.judging);
  if (log) {
    *log << "rcm adapt: " << model.images.size() << " map images: " << split.held.size()
         << " held aside, " << split.supervising.size() << " to train on; ";
    if (by_localization) {
      std::ostringstream m;
      m << "the rule localises the held-aside images in the map of the others (camera spacing "
        << std::setprecision(3) << spacing << ")";
      *log << m.str();
    } else {
      *log << split.judging.size() << " judging pairs (" << judging_file.string() << ")";
    }
    *log << std::endl;
  }
  auto finish = [&]() {
    if (!r.kept && o.force && fs::exists(kept_path, ec)) {
      fs::remove(kept_path, ec);  // an earlier verdict, replaced by this one
    }
    r.seconds = SecondsSince(start_time);
    WriteJsonFile(r.report, ToJson(r));
    return r;
  };
  const int held = static_cast<int>(split.held.size());
  if (by_localization && held < o.min_held_queries) {
    std::ostringstream d;
    d << "not adapted: " << held << " held-aside images, the rule needs " << o.min_held_queries
      << " (a larger map, or a larger --held-share); " << o.weights << " stays the map's weights";
    r.decision = d.str();
    return finish();
  }
  if (!by_localization && r.judging_pairs < o.min_judging_pairs) {
    std::ostringstream d;
    d << "not adapted: " << r.judging_pairs << " judging pairs, the rule needs "
      << o.min_judging_pairs << " (a larger map, or more points shared with the held-aside "
      << "images); " << o.weights << " stays the map's weights";
    r.decision = d.str();
    return finish();
  }

  // 2. Supervision: SIFT at the map's cameras on the supervising views only.
  const fs::path views = work / "views";
  LinkViews(views, images, split.supervising);
  WriteCamerasFile(work / "views_cameras.txt", model, split.supervising);
  SfmOptions sfm;
  sfm.images = views.string();
  sfm.output = (work / "supervision").string();
  sfm.method = "sift";
  sfm.poses = (work / "views_cameras.txt").string();
  sfm.overwrite = true;
  sfm.colmap = o.colmap;
  // Exhaustive SIFT pairs cost little up to a few dozen views; beyond, the
  // map's own co-visible pairs.
  if (split.supervising.size() > 50) {
    std::string pairs;
    for (const auto& [a, b] : split.covisible) pairs += a + ' ' + b + '\n';
    WriteTextFileAtomically(work / "views_pairs.txt", pairs);
    sfm.pairs = (work / "views_pairs.txt").string();
  }
  const SfmResult sfm_result = RunSfm(sfm);
  ReconstructionPairOptions pack;
  pack.max_side = 512;
  pack.max_triangle_edge = 96;
  ReconstructionPairsResult depth = PairsFromReconstruction(sfm_result.model_dir, views, pack);
  r.depth_pairs = static_cast<int>(depth.set.size());
  r.depth_coverage = depth.mean_valid_depth;
  if (log) {
    std::ostringstream m;  // formatted here: the stream's own settings stay as they are
    m << "rcm adapt: supervision: SIFT at the map's cameras, " << sfm_result.verified_matches
      << " verified matches; " << r.depth_pairs << " depth pairs, " << std::fixed
      << std::setprecision(1) << 100 * r.depth_coverage << " % of pixels with depth ("
      << std::setprecision(0) << SecondsSince(start_time) << " s)";
    *log << m.str() << std::endl;
  }

  // 3. Fine-tuning: half depth pairs, half homographies of the photos.
  std::string photos = o.photos;
  if (photos.empty()) {
    photos = (work / "photos.safetensors").string();
    PackPhotosOptions p;
    p.max_side = 1024;
    p.val_fraction = 0;
    p.force = true;
    PackPhotoFolders({views.string()}, photos, p);
  }
  HomographyPairOptions homographies;
  homographies.width = 512;
  homographies.height = 384;
  homographies.max_scale = 6;
  homographies.Check();
  auto photo_pack =
      std::make_shared<const PhotoPack>(ReadPhotoPack(photos).Split(PhotoSplit::kTrain));
  RCM_CHECK(photo_pack->size() > 0, "photo pack ", photos, " has no training photos");
  auto homography_source = std::make_shared<HomographyPairSource>(photo_pack, homographies);
  DepthPairOptions depth_options;
  depth_options.max_long_side = 512;
  depth_options.sparse_depth = true;
  auto depth_source = std::make_shared<DepthPairSource>(
      std::make_shared<const DepthPairSet>(std::move(depth.set)), depth_options);
  auto train = std::make_shared<MixedPairSource>(homography_source, depth_source, 0.5);
  TrainerOptions t = RecipeOptions(start->config.variant, o.weights, 60 * o.minutes, work / "train");
  t.progress = log != nullptr;
  t.freeze_norm_statistics = o.freeze_norm_statistics;
  const auto train_time = Clock::now();
  Trainer trainer(t, train);
  const TrainResult trained = trainer.Run();
  r.trained = true;
  r.steps = trained.last_step;
  r.train_seconds = SecondsSince(train_time);
  RcmModel adapted = trainer.model();
  InterpolateWeights(*adapted, *start, o.alpha, o.weights);
  std::map<std::string, std::string> metadata = ReadSafetensorsMetadata(o.weights);
  std::ostringstream alpha;
  alpha << o.alpha;
  metadata["adapted_to"] = fs::weakly_canonical(fs::absolute(o.map)).string();
  metadata["adapt_steps"] = std::to_string(r.steps);
  metadata["interpolated_from"] = fs::path(o.weights).filename().string();
  metadata["interpolation_alpha"] = alpha.str();
  const fs::path candidate = work / "adapted.safetensors";
  ExportWeights(candidate.string(), *adapted, metadata);
  // The run's checkpoint (weights and optimizer state) is not needed again.
  fs::remove_all(work / "train" / "checkpoints", ec);
  if (log) {
    std::ostringstream m;
    m << "rcm adapt: " << r.steps << " steps in " << std::fixed << std::setprecision(0)
      << r.train_seconds << " s; " << std::defaultfloat << o.alpha << " of them and "
      << 1 - o.alpha << " of " << o.weights << " in " << candidate.string();
    *log << m.str() << std::endl;
  }

  // 4. The rule.
  std::ostringstream d;
  if (by_localization) {
    // The held-aside images as queries with the map's cameras, localised in
    // the map of the others, scored against their poses in the map.
    const fs::path queries = work / "held_queries.txt", cameras = work / "held_cameras.txt";
    std::vector<QueryCamera> list;
    for (const std::string& name : split.held) {
      list.push_back({name, model.cameras.at(ImageNamed(model, name).camera_id)});
    }
    WriteQueryList(queries, list);
    WriteCamerasFile(cameras, model, split.held);
    auto judge = [&](const std::string& weights, const std::string& name) {
      if (log) {
        *log << "rcm adapt: the " << held << " held-aside images localised with the " << name
             << " weights (" << weights << ")" << std::endl;
      }
      LocalizeOptions l;
      l.map = o.map;
      l.map_images = images;
      l.queries = queries.string();
      l.query_images = images;
      l.method = o.method;
      l.matcher.weights = weights;
      l.exclude_map_images = split.held;
      l.output = (work / (name + "_localize.txt")).string();
      l.overwrite = true;
      l.progress = log;
      Localize(l);
      LocalizationEvaluationOptions e;
      e.thresholds = {{o.localization_rule.placed_spacings * spacing,
                       o.localization_rule.placed_degrees}};
      return EvaluateLocalization(l.output, cameras, e);
    };
    r.start_localization = judge(o.weights, "start");
    r.adapted_localization = judge(candidate.string(), "adapted");
    r.localization_verdict = JudgeByLocalization(r.start_localization, r.adapted_localization,
                                                 spacing, o.localization_rule);
    r.kept = r.localization_verdict.kept;
    d << r.localization_verdict.decision;
    if (log) {
      *log << "rcm adapt: start   " << Figures(r.start_localization, spacing)
           << "\nrcm adapt: adapted " << Figures(r.adapted_localization, spacing) << std::endl;
    }
  } else {
    int long_side = 0;
    for (const auto& [id, c] : model.cameras) long_side = std::max({long_side, c.width, c.height});
    auto judge = [&](const std::string& weights, const std::string& name) {
      PoseEvaluationOptions e;
      e.pairs = judging_file.string();
      e.image_root = images;
      e.resize_long_side =
          o.judge_long_side > 0 && long_side > o.judge_long_side ? o.judge_long_side : 0;
      e.common.methods = {o.method};
      e.common.weights = {weights};
      e.common.seeds = o.seeds;
      e.common.json = (work / (name + "_eval.json")).string();
      e.common.progress = log;
      const EvaluationResult er = EvaluatePose(e);
      return PoseSummaryFromJson(er.json.at(o.method));
    };
    r.start = judge(o.weights, "start");
    r.adapted = judge(candidate.string(), "adapted");
    r.kept = r.adapted.auc[1] >= r.start.auc[1] + o.min_auc10_gain &&
             r.adapted.auc[0] >= r.start.auc[0];
    d << std::fixed << std::setprecision(1) << (r.kept ? "kept" : "not kept") << ": AUC@10 "
      << r.start.auc[1] << " -> " << r.adapted.auc[1] << " (the rule asks +" << o.min_auc10_gain
      << "), AUC@5 " << r.start.auc[0] << " -> " << r.adapted.auc[0] << " (not lower)";
    if (log) {
      *log << "rcm adapt: start   " << Figures(r.start) << "\nrcm adapt: adapted "
           << Figures(r.adapted) << std::endl;
    }
  }
  r.decision = d.str();
  if (r.kept) {
    fs::copy_file(candidate, kept_path, fs::copy_options::overwrite_existing);
    r.weights = kept_path;
  }
  if (log) *log << "rcm adapt: " << r.decision << std::endl;
  return finish();
}

nlohmann::ordered_json ToJson(const AdaptResult& r) {
  nlohmann::ordered_json j;
  j["start_weights"] = r.start_weights;
  j["supervising"] = r.supervising;
  j["held"] = r.held;
  j["judging_pairs"] = r.judging_pairs;
  j["trained"] = r.trained;
  j["depth_pairs"] = r.depth_pairs;
  j["depth_coverage"] = r.depth_coverage;
  j["steps"] = r.steps;
  j["train_seconds"] = r.train_seconds;
  j["seconds"] = r.seconds;
  j["rule"] = r.rule;
  if (r.trained && r.rule == "localize") {
    j["spacing"] = r.spacing;
    j["start"] = ToJson(r.start_localization);
    j["adapted"] = ToJson(r.adapted_localization);
    const LocalizationVerdict& v = r.localization_verdict;
    j["verdict"] = {{"placed_start", v.placed_start},   {"placed_adapted", v.placed_adapted},
                    {"both_placed", v.both_placed},     {"closer", v.closer},
                    {"sign_test_p", v.sign_test_p}};
  } else if (r.trained) {
    j["start"] = ToJson(r.start);
    j["adapted"] = ToJson(r.adapted);
  }
  j["kept"] = r.kept;
  j["decision"] = r.decision;
  j["weights"] = r.weights.string();
  return j;
}

}  // namespace rcm
