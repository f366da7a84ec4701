#include "rcm/eval/training_validation.h"

#include <cctype>
#include <iostream>
#include <memory>

#include "rcm/eval/homography_benchmark.h"
#include "rcm/eval/pose_benchmark.h"
#include "rcm/eval/runner.h"
#include "rcm/matching/rcm_matcher.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

void RealDataValidationOptions::Check() const {
  RCM_CHECK(every >= 0, "real-data validation: every must be >= 0, got ", every);
  RCM_CHECK(pose_pairs.empty() == pose_images.empty(),
            "real-data validation: the pose benchmark needs both a pairs file and an image root");
  RCM_CHECK(max_keypoints >= 1, "real-data validation: max_keypoints must be >= 1");
  for (const auto& b : baselines) {
    const MatcherMethod m = ParseMatcherMethod(b);
    RCM_CHECK(m != MatcherMethod::kRcm && m != MatcherMethod::kRcmLite,
              "real-data validation: baseline '", b, "' is not an OpenCV method");
  }
}

std::string BenchmarkLabel(const fs::path& path) {
  fs::path p = path;
  if (fs::is_regular_file(p) || p.has_extension()) p = p.parent_path();
  std::string name = p.filename().string();
  if (name.empty()) name = p.parent_path().filename().string();
  for (char& c : name) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_') c = '_';
  }
  return name;
}

namespace {

// The benchmarks, loaded once.
struct Benchmarks {
  std::vector<std::pair<std::string, std::vector<HomographyPair>>> homography;
  std::string pose_label;
  std::vector<PosePair> pose;
};

Benchmarks Load(const RealDataValidationOptions& o) {
  Benchmarks b;
  for (const auto& dir : o.homography_dirs) {
    std::vector<HomographyPair> pairs;
    for (const fs::path& seq : FindHomographySequences({dir})) {
      for (HomographyPair& p : LoadHomographySequence(seq)) pairs.push_back(std::move(p));
    }
    b.homography.emplace_back(BenchmarkLabel(dir), std::move(pairs));
  }
  if (!o.pose_pairs.empty()) {
    RCM_CHECK(fs::is_directory(o.pose_images), "image root ", o.pose_images.string(),
              " is not a folder");
    b.pose = ReadPosePairs(o.pose_pairs);
    b.pose_label = BenchmarkLabel(o.pose_pairs);
  }
  return b;
}

std::map<std::string, double> Evaluate(Matcher& matcher, const Benchmarks& b,
                                               const fs::path& pose_images) {
  std::map<std::string, double> m;
  RunOptions run;
  run.label = matcher.Name();
  for (const auto& [label, pairs] : b.homography) {
    const auto s = SummarizeHomography(RunHomographyEval(matcher, pairs, {}, run));
    m[label + "_acc1"] = s.accuracy[0];
    m[label + "_acc3"] = s.accuracy[1];
    m[label + "_acc5"] = s.accuracy[2];
    m[label + "_matches"] = s.matches;
  }
  if (!b.pose.empty()) {
    const auto s = SummarizePose(RunPoseEval(matcher, b.pose, pose_images, 0, {}, run));
    m[b.pose_label + "_auc5"] = s.auc[0] / 100;
    m[b.pose_label + "_auc10"] = s.auc[1] / 100;
    m[b.pose_label + "_auc20"] = s.auc[2] / 100;
    m[b.pose_label + "_matches"] = s.matches;
  }
  return m;
}

MatcherOptions MatcherFor(const RealDataValidationOptions& o) {
  MatcherOptions m;
  m.max_keypoints = o.max_keypoints;
  m.match_threshold = o.match_threshold;
  m.resize_long_side = o.resize_long_side;
  return m;
}

}  // namespace

std::map<std::string, double> RealDataMetrics(Matcher& matcher,
                                              const RealDataValidationOptions& options) {
  options.Check();
  return Evaluate(matcher, Load(options), options.pose_images);
}

ValidationExtension RealDataValidation(const RealDataValidationOptions& options,
                                       int64_t last_step) {
  options.Check();
  auto benchmarks = std::make_shared<const Benchmarks>(Load(options));
  ValidationExtension ext;
  std::vector<std::pair<std::string, std::string>> plotted;  // metric, its legend
  for (const auto& [label, pairs] : benchmarks->homography) {
    for (const char* k : {"_acc1", "_acc3", "_acc5", "_matches"}) ext.metric_names.push_back(label + k);
    ext.plotted.push_back(label + "_acc3");
  }
  if (!benchmarks->pose.empty()) {
    for (const char* k : {"_auc5", "_auc10", "_auc20", "_matches"}) {
      ext.metric_names.push_back(benchmarks->pose_label + k);
    }
    ext.plotted.push_back(benchmarks->pose_label + "_auc10");
  }
  // The baselines, once, through the same code.
  for (const auto& name : options.baselines) {
    MatcherOptions mo = MatcherFor(options);
    mo.method = ParseMatcherMethod(name);
    const auto matcher = CreateMatcher(mo);
    const auto m = Evaluate(*matcher, *benchmarks, options.pose_images);
    std::cerr << "rcm train: baseline " << name << " on real data:";
    for (const auto& metric : ext.plotted) {
      const double v = m.at(metric);
      std::cerr << " " << metric << " " << v;
      ext.reference_lines.emplace_back(name + " " + metric, v);
    }
    std::cerr << std::endl;
  }
  const RealDataValidationOptions o = options;
  ext.evaluate_model = [o, benchmarks, last_step](RcmModel model, int64_t step) {
    std::map<std::string, double> none;
    if (o.every > 0 && step % o.every != 0 && step != last_step) return none;
    MatcherOptions mo = MatcherFor(o);
    mo.method = model->config.variant == Variant::kRcmLite ? MatcherMethod::kRcmLite
                                                           : MatcherMethod::kRcm;
    const auto matcher = CreateRcmMatcher(mo, model);
    return Evaluate(*matcher, *benchmarks, o.pose_images);
  };
  return ext;
}

}  // namespace rcm
