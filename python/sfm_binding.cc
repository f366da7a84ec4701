// rcm sfm for Python (rcm.sfm, and rcm.distributed's steps: _rcm.plan_sfm,
// SfmPlan.shards, SfmShardMatcher, store_sfm_shard_files, finish_sfm) and
// rcm.eval_sfm: the library's own calls (sfm/reconstruction.h,
// sfm/sfm_shards.h, sfm/sfm_evaluation.h) behind rcm sfm's keyword arguments.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cstdint>
#include <iostream>
#include <iterator>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "python/binding_util.h"
#include "rcm/matching/image_set_matcher.h"
#include "rcm/matching/matcher.h"
#include "rcm/sfm/reconstruction.h"
#include "rcm/sfm/sfm_evaluation.h"
#include "rcm/sfm/sfm_shards.h"
#include "rcm/util/malloc_tuning.h"

namespace py = pybind11;

namespace rcm {
namespace {

// rcm sfm's options from the keyword arguments of rcm.sfm / _rcm.plan_sfm.
SfmOptions MakeSfmOptions(const std::string& images, const std::string& output,
                          const std::string& method, std::optional<std::string> weights,
                          const std::string& pairs, const std::string& tracks,
                          std::optional<int> resize, int max_keypoints, bool single_camera,
                          std::optional<std::string> camera, bool resume, bool overwrite,
                          int threads, int cache_images, bool progress) {
  SfmOptions o;
  CheckFileExists(images, "image folder");
  o.images = images;
  o.output = output;
  o.method = method;
  if (weights) {
    CheckFileExists(*weights, "weights file");
    o.matcher.weights = *weights;
  }
  o.pairs = pairs;
  o.tracks.merging = AsValueError([&] { return ParseTrackMerging(tracks); });
  if (resize && *resize <= 0) throw py::value_error("resize must be > 0, or None");
  o.matcher.resize_long_side = resize.value_or(0);
  o.matcher.max_keypoints = max_keypoints;
  o.single_camera = single_camera;
  o.camera = camera.value_or("");
  o.resume = resume;
  o.overwrite = overwrite;
  o.threads = threads;
  o.matcher.threads = threads;
  o.cache_images = cache_images;
  o.progress = progress ? &std::cerr : nullptr;
  AsValueError([&] {
    o.Check();
    return 0;
  });
  return o;
}

// Defines m.`name` with rcm sfm's keyword arguments (one list for rcm.sfm and
// _rcm.plan_sfm, so that they never drift apart); `fn` gets the SfmOptions
// built from them (MakeSfmOptions).
template <typename Fn>
void DefSfmFunction(py::module_& m, const char* name, Fn fn, const char* doc) {
  m.def(
      name,
      [fn](const std::string& images, const std::string& output, const std::string& method,
         std::optional<std::string> weights, const std::string& pairs, const std::string& tracks,
         std::optional<int> resize, int max_keypoints, bool single_camera,
         std::optional<std::string> camera, bool resume, bool overwrite, int threads,
         int cache_images, bool progress) {
        const SfmOptions o = MakeSfmOptions(images, output, method, weights, pairs, tracks, resize,
                                            max_keypoints, single_camera, camera, resume,
                                            overwrite, threads, cache_images, progress);
        return fn(o);
      },
      py::arg("images"), py::arg("output"), py::kw_only(), py::arg("method") = "rcm",
      py::arg("weights") = py::none(), py::arg("pairs") = "exhaustive",
      py::arg("tracks") = "snap", py::arg("resize") = py::none(),
      py::arg("max_keypoints") = 2048, py::arg("single_camera") = true,
      py::arg("camera") = py::none(), py::arg("resume") = false, py::arg("overwrite") = false,
      py::arg("threads") = 0, py::arg("cache_images") = 16, py::arg("progress") = false,
      doc);
}

py::dict SfmResultDict(const SfmResult& r) {
  py::dict d;
  d["images"] = r.images;
  d["skipped"] = r.skipped;
  d["pairs"] = r.pairs;
  d["pairs_matched"] = r.pairs_matched;
  d["pairs_resumed"] = r.pairs_resumed;
  d["matching_seconds"] = r.matching_seconds;
  d["extractions"] = r.extractions;
  d["zoomed"] = r.zoomed;
  d["verified_matches"] = r.verified_matches;
  d["registered"] = r.registered;
  d["models"] = r.models;
  d["model_dir"] = r.model_dir.string();
  py::list t;
  for (const auto& tr : r.track_reports) {
    py::dict x;
    x["merging"] = TrackMergingName(tr.merging);
    x["raw_matches"] = tr.raw_matches;
    x["kept_matches"] = tr.kept_matches;
    x["tracks"] = tr.tracks;
    x["track_length_mean"] = tr.track_length_mean;
    t.append(x);
  }
  d["tracks"] = t;
  return d;
}

// The matcher settings a worker needs to build the driver's matcher (plain
// values, so that Dask can ship them), and back.
py::dict MatcherOptionsDict(const MatcherOptions& m, int cache_images) {
  py::dict d;
  d["method"] = MatcherMethodName(m.method);
  d["weights"] = m.weights;
  d["max_keypoints"] = m.max_keypoints;
  if (m.match_threshold) {
    d["match_threshold"] = *m.match_threshold;
  } else {
    d["match_threshold"] = py::none();
  }
  d["keypoint_threshold"] = m.keypoint_threshold;
  d["resize_long_side"] = m.resize_long_side;
  d["max_features"] = m.max_features;
  d["ratio"] = m.ratio;
  d["device"] = m.device;
  d["precision"] = PrecisionName(m.precision);
  if (m.max_fine_std) {
    d["max_fine_std"] = *m.max_fine_std;
  } else {
    d["max_fine_std"] = py::none();
  }
  d["cache_images"] = cache_images;
  return d;
}

ImageSetMatcherOptions MatcherOptionsFromDict(const py::dict& d, int threads) {
  ImageSetMatcherOptions o;
  try {
    o.matcher.method = AsValueError([&] { return ParseMatcherMethod(d["method"].cast<std::string>()); });
    o.matcher.weights = d["weights"].cast<std::string>();
    o.matcher.max_keypoints = d["max_keypoints"].cast<int>();
    if (!d["match_threshold"].is_none()) o.matcher.match_threshold = d["match_threshold"].cast<float>();
    o.matcher.keypoint_threshold = d["keypoint_threshold"].cast<float>();
    o.matcher.resize_long_side = d["resize_long_side"].cast<int>();
    o.matcher.max_features = d["max_features"].cast<int>();
    o.matcher.ratio = d["ratio"].cast<float>();
    o.matcher.device = d["device"].cast<std::string>();
    if (d.contains("max_fine_std") && !d["max_fine_std"].is_none()) {
      o.matcher.max_fine_std = d["max_fine_std"].cast<float>();
    }
    if (d.contains("precision")) {
      o.matcher.precision =
          AsValueError([&] { return ParsePrecision(d["precision"].cast<std::string>()); });
    }
    o.cache_images = d["cache_images"].cast<int>();
  } catch (const py::error_already_set& e) {
    throw py::value_error(std::string("matcher settings: ") + e.what());
  } catch (const py::cast_error& e) {
    throw py::value_error(std::string("matcher settings: ") + e.what());
  }
  o.matcher.threads = threads;
  AsValueError([&] {
    o.Check();
    o.matcher.Check();
    return 0;
  });
  return o;
}

// A worker's matcher for rcm sfm's shards: one ImageSetMatcher over the
// plan's images, kept between shards (its cache too). Not shared by threads:
// a lock serialises calls.
class PySfmShardMatcher {
 public:
  PySfmShardMatcher(std::vector<std::string> paths, std::vector<std::string> names,
                    std::string method, const py::dict& settings, int threads)
      : names_(std::move(names)), method_(std::move(method)) {
    if (paths.size() != names_.size()) {
      throw py::value_error("paths and names differ in length (" + std::to_string(paths.size()) +
                            " and " + std::to_string(names_.size()) + ")");
    }
    const ImageSetMatcherOptions o = MatcherOptionsFromDict(settings, threads);
    if (TakesWeights(o.matcher.method)) CheckFileExists(o.matcher.weights, "weights file");
    cache_images_ = o.cache_images;
    py::gil_scoped_release release;
    matcher_ = CreateImageSetMatcher(paths, o);
  }

  py::dict Match(int index, const std::vector<std::pair<int, int>>& pairs) {
    // In an order that reuses the cached images, as rcm sfm's one process
    // (the files are the same in any order; the driver sorts the errors);
    // a pair naming no image of the set first, so that MatchSfmShard refuses
    // the shard before it matches anything.
    const int n = static_cast<int>(names_.size());
    std::vector<std::pair<int, int>> invalid;
    std::copy_if(pairs.begin(), pairs.end(), std::back_inserter(invalid), [n](const auto& p) {
      return p.first < 0 || p.first >= n || p.second < 0 || p.second >= n;
    });
    SfmShard shard{index, invalid.empty() ? OrderPairsForCache(pairs, cache_images_) : invalid};
    SfmShardResult r;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      r = MatchSfmShard(shard, names_, method_, *matcher_);
    }
    py::list files;
    for (const SfmShardFile& f : r.files) files.append(py::make_tuple(f.path, py::bytes(f.bytes)));
    py::dict d;
    d["index"] = r.index;
    d["files"] = files;
    d["pairs_matched"] = r.pairs_matched;
    d["errors"] = r.errors;
    d["extractions"] = r.stats.extractions;
    d["cache_hits"] = r.stats.cache_hits;
    d["zoomed"] = r.stats.zoomed;
    d["seconds"] = r.seconds;
    return d;
  }

 private:
  std::vector<std::string> names_;
  std::string method_;
  int cache_images_ = 16;
  std::unique_ptr<ImageSetMatcher> matcher_;
  std::mutex mutex_;
};

}  // namespace

void DefSfmFunctions(py::module_& m) {
  DefSfmFunction(
      m, "sfm",
      [](const SfmOptions& o) {
        SfmResult r;
        {
          py::gil_scoped_release release;
          r = RunSfm(o);
        }
        return SfmResultDict(r);
      },
      "`rcm sfm` in this process: photos to a COLMAP reconstruction in OUTPUT/sparse; returns a "
      "summary dict. rcm.sfm(..., client=...) runs the matching on a Dask cluster.");

  // rcm sfm in steps (issue 19), for rcm.distributed: plan, shards, finish.
  py::class_<SfmPlan>(m, "SfmPlan", "rcm sfm's images, pairs and output folder (_rcm.plan_sfm).")
      .def_property_readonly("images", [](const SfmPlan& p) { return p.images; })
      .def_property_readonly("paths", [](const SfmPlan& p) { return p.paths; })
      .def_property_readonly("skipped", [](const SfmPlan& p) { return p.skipped; })
      .def_property_readonly("pairs", [](const SfmPlan& p) { return p.pairs; })
      .def_property_readonly("todo", [](const SfmPlan& p) { return p.todo; })
      .def_property_readonly("output", [](const SfmPlan& p) { return p.options.output; })
      .def_property_readonly("images_dir", [](const SfmPlan& p) { return p.options.images; })
      .def_property_readonly("method", [](const SfmPlan& p) { return p.options.method; })
      .def_property_readonly("matcher_settings", [](const SfmPlan& p) {
        return MatcherOptionsDict(p.options.matcher, p.options.cache_images);
      })
      .def(
          "shards",
          [](const SfmPlan& p, int block_images) {
            std::vector<ImagePair> todo;
            for (const int i : p.todo) todo.push_back(p.pairs[i]);
            const auto shards = AsValueError([&] { return ShardSfmPairs(todo, block_images); });
            py::list out;
            for (const SfmShard& s : shards) out.append(s.pairs);
            return out;
          },
          py::arg("block_images"),
          "The pairs still to match in shards of image blocks (sfm_shards.h): a list of lists "
          "of (i, j).");
  DefSfmFunction(
      m, "plan_sfm",
      [](const SfmOptions& o) {
        if (o.method == "colmap-sift") {
          throw py::value_error("colmap-sift runs COLMAP's own matching; it has no shards to "
                                "distribute (run it without a client)");
        }
        py::gil_scoped_release release;
        return PlanSfm(o);
      },
      "rcm sfm's steps 1-2 (images, pairs, the output folder taken over): an SfmPlan.");
  m.def(
      "finish_sfm",
      [](const SfmPlan& plan, int pairs_matched, double seconds, int64_t extractions,
         const std::vector<std::string>& errors, int64_t zoomed) {
        SfmMatchingReport report;
        report.pairs_matched = pairs_matched;
        report.seconds = seconds;
        report.extractions = extractions;
        report.zoomed = zoomed;
        report.errors = errors;
        SfmResult r;
        {
          py::gil_scoped_release release;
          r = FinishSfm(plan, report);
        }
        return SfmResultDict(r);
      },
      py::arg("plan"), py::kw_only(), py::arg("pairs_matched") = 0, py::arg("seconds") = 0.0,
      py::arg("extractions") = 0, py::arg("errors") = std::vector<std::string>{},
      py::arg("zoomed") = 0,
      "rcm sfm's steps 4-6 over the match files in OUTPUT: tracks, database, COLMAP's "
      "verification and mapper; returns rcm.sfm's dict. Raises RuntimeError listing failed "
      "pairs when `errors` is not empty.");
  py::class_<PySfmShardMatcher>(m, "SfmShardMatcher",
                                "A worker's matcher for rcm sfm's shards, kept between them.")
      .def(py::init<std::vector<std::string>, std::vector<std::string>, std::string, py::dict,
                    int>(),
           py::arg("paths"), py::arg("names"), py::arg("method"), py::arg("settings"),
           py::arg("threads") = 1)
      .def("match", &PySfmShardMatcher::Match, py::arg("index"), py::arg("pairs"),
           "Matches a shard's pairs: a dict of files [(path, bytes)], pairs_matched, errors, "
           "extractions, cache_hits, seconds.");
  m.def(
      "keep_freed_memory_for_reuse", &KeepFreedMemoryForReuse,
      "Process-wide: glibc keeps freed memory for reuse instead of returning it (what the rcm "
      "executables do at start; rcm/util/malloc_tuning.h). For processes that only run rcm, "
      "such as rcm.distributed's Dask workers: Dask starts them with MALLOC_TRIM_THRESHOLD_=65536, "
      "and every large tensor then faults its pages in again.");
  m.def(
      "store_sfm_shard_files",
      [](const std::string& output, const std::vector<std::pair<std::string, py::bytes>>& files) {
        std::vector<SfmShardFile> f;
        for (const auto& [path, bytes] : files) f.push_back({path, std::string(bytes)});
        py::gil_scoped_release release;
        StoreSfmShardFiles(output, f);
      },
      py::arg("output"), py::arg("files"),
      "Writes a shard's files into the output folder, each whole or not at all.");

  m.def(
      "eval_sfm",
      [](const std::string& model, const std::string& cameras) {
        CheckFileExists(model, "model folder");
        CheckFileExists(cameras, "ground-truth cameras file");
        SfmEvaluation e;
        {
          py::gil_scoped_release release;
          e = EvaluateSfm(model, cameras);
        }
        return JsonToPython(ToJson(e));
      },
      py::arg("model"), py::arg("cameras"),
      "`rcm eval sfm`: returns the dict its --json writes.");
}

}  // namespace rcm
