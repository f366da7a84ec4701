// `import rcm`: the C++ engine for numpy users (issue 11). A thin pybind11
// layer over the library's own calls: CreateMatcher (the matcher `rcm match`
// builds; rcm.Matcher in matcher_binding.cc), EvaluateHomography /
// EvaluatePose (what `rcm eval` runs), rcm sfm (sfm_binding.cc), rcm
// localize (localize_binding.cc). Links
// LibTorch's C++ library, so no PyTorch is needed at run time.
//
// Errors: missing files raise FileNotFoundError, bad arguments and arrays of
// the wrong dtype, rank or channel count ValueError, everything else (corrupt
// files, mismatched weights, ...) RuntimeError, with rcm's message.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <iostream>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "rcm/eval/evaluation.h"
#include "rcm/matching/matcher.h"
#include "rcm/model/kernel_cache.h"
#include "rcm/util/check.h"
#include "python/binding_util.h"

namespace py = pybind11;

namespace rcm {
namespace {



// The shared keyword arguments of eval_homography and eval_pose.
EvaluationOptions MakeEvaluation(const std::vector<std::string>& methods,
                                 const std::vector<std::string>& weights, int max_keypoints,
                                 std::optional<float> match_threshold, int max_features,
                                 float ratio, const std::string& device, std::optional<int> threads,
                                 const std::string& ransac, std::optional<double> ransac_threshold,
                                 int seed, int seeds, int max_pairs,
                                 std::optional<std::string> json,
                                 std::optional<std::string> report,
                                 std::optional<std::string> results, bool resume, bool progress) {
  EvaluationOptions o;
  for (const auto& m : methods) {
    AsValueError([&] { return ParseMatcherMethod(m); });
  }
  o.methods = methods;
  for (const auto& w : weights) {
    const auto eq = w.find('=');
    CheckFileExists(eq == std::string::npos ? w : w.substr(eq + 1), "weights file");
  }
  o.weights = weights;
  o.matcher.max_keypoints = max_keypoints;
  o.matcher.match_threshold = match_threshold;
  o.matcher.max_features = max_features;
  o.matcher.ratio = ratio;
  o.matcher.device = device;
  if (threads) {
    if (*threads <= 0) throw py::value_error("threads must be >= 1, or None");
    o.matcher.threads = *threads;
    cv::setNumThreads(*threads);
  }
  if (ransac != "ransac" && ransac != "magsac") {
    throw py::value_error("ransac must be 'ransac' or 'magsac', got '" + ransac + "'");
  }
  o.ransac = ransac;
  if (ransac_threshold) {
    if (!(*ransac_threshold > 0)) throw py::value_error("ransac_threshold must be > 0, or None");
    o.ransac_threshold = *ransac_threshold;
  }
  o.seed = seed;
  if (seeds < 1) throw py::value_error("seeds must be >= 1");
  o.seeds = seeds;
  if (max_pairs < 0) throw py::value_error("max_pairs must be >= 0");
  o.max_pairs = max_pairs;
  o.json = json.value_or("");
  o.report = report.value_or("");
  o.results = results.value_or("");
  o.resume = resume;
  o.progress = progress ? &std::cerr : nullptr;
  AsValueError([&] {
    o.matcher.Check();
    return 0;
  });
  return o;
}

// Evaluation errors that are the caller's arguments become ValueError or
// FileNotFoundError; checks of files and folders happen before matching.
template <typename Fn>
py::object RunEvaluation(Fn fn) {
  EvaluationResult r;
  {
    py::gil_scoped_release release;
    r = fn();
  }
  if (r.all_failed) {
    throw std::runtime_error("every pair failed: nothing was measured (" +
                             (r.notes.empty() ? std::string() : r.notes.front()) + ")");
  }
  return JsonToPython(r.json);
}

}  // namespace
}  // namespace rcm

PYBIND11_MODULE(_rcm, m) {
  using namespace rcm;
  m.doc() =
      "RCM feature matching (Lu & Du, ECCV 2024) in C++: rcm.Matcher(...).match(image0, image1), "
      "rcm.eval_homography(...), rcm.eval_pose(...). No PyTorch needed.";
#ifdef RCM_VERSION
  m.attr("__version__") = RCM_VERSION;
#endif
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const rcm::Error& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
    }
  });

  DefMatcherClasses(m);

  m.def(
      "set_kernel_cache_capacity",
      [](int capacity) {
        if (capacity < 0) throw py::value_error("capacity must be >= 0");
        return SetKernelCacheCapacity(capacity);
      },
      py::arg("capacity"),
      "Bounds oneDNN's process-wide cache of compiled convolution kernels (default 1024, 0: off) "
      "and returns the previous capacity. A long-running program that matches images of many "
      "sizes calls it once with 0 to keep its resident memory flat; see docs/robustness.md.");
  m.def("kernel_cache_capacity", &KernelCacheCapacity,
        "The capacity of oneDNN's kernel cache (see set_kernel_cache_capacity).");

  m.def(
      "eval_homography",
      [](const std::vector<std::string>& dirs, const std::vector<std::string>& methods,
         const std::vector<std::string>& weights, std::optional<int> resize, int max_keypoints,
         std::optional<float> match_threshold, int max_features, float ratio,
         const std::string& device, std::optional<int> threads, const std::string& ransac,
         std::optional<double> ransac_threshold, int seed, int seeds, int max_pairs,
         std::optional<std::string> json, std::optional<std::string> report,
         std::optional<std::string> results, bool resume, bool progress) {
        HomographyEvaluationOptions o;
        for (const auto& d : dirs) CheckFileExists(d, "folder");
        o.dirs = dirs;
        if (resize && *resize <= 0) throw py::value_error("resize must be > 0, or None");
        o.resize_long_side = resize.value_or(0);
        o.common = MakeEvaluation(methods, weights, max_keypoints, match_threshold, max_features,
                                  ratio, device, threads, ransac, ransac_threshold, seed,
                                  seeds, max_pairs, json, report, results, resume, progress);
        return RunEvaluation([&] { return EvaluateHomography(o); });
      },
      py::arg("dirs"), py::kw_only(), py::arg("methods") = std::vector<std::string>{"rcm"},
      py::arg("weights") = std::vector<std::string>{}, py::arg("resize") = py::none(),
      py::arg("max_keypoints") = 2048, py::arg("match_threshold") = py::none(),
      py::arg("max_features") = 4096, py::arg("ratio") = 0.8f, py::arg("device") = "cpu",
      py::arg("threads") = py::none(), py::arg("ransac") = "ransac",
      py::arg("ransac_threshold") = py::none(), py::arg("seed") = 0, py::arg("seeds") = 1,
      py::arg("max_pairs") = 0,
      py::arg("json") = py::none(), py::arg("report") = py::none(), py::arg("results") = py::none(),
      py::arg("resume") = false, py::arg("progress") = false,
      "`rcm eval homography`: returns the dict its --json writes ({method: summary}).");

  DefSfmFunctions(m);

  DefLocalizeFunctions(m);
  DefAdaptFunction(m);

  m.def(
      "eval_pose",
      [](const std::string& pairs, const std::string& image_root,
         const std::vector<std::string>& methods, const std::vector<std::string>& weights,
         std::optional<int> resize, std::optional<double> epi_threshold, bool scannet,
         int max_keypoints, std::optional<float> match_threshold, int max_features, float ratio,
         const std::string& device, std::optional<int> threads, const std::string& ransac,
         std::optional<double> ransac_threshold, int seed, int seeds, int max_pairs,
         std::optional<std::string> json, std::optional<std::string> report,
         std::optional<std::string> results, bool resume, bool progress) {
        PoseEvaluationOptions o;
        CheckFileExists(pairs, "pairs file");
        CheckFileExists(image_root, "image root");
        o.pairs = pairs;
        o.image_root = image_root;
        if (resize && *resize <= 0) throw py::value_error("resize must be > 0, or None");
        o.resize_long_side = resize.value_or(0);
        if (epi_threshold && !(*epi_threshold > 0)) {
          throw py::value_error("epi_threshold must be > 0, or None");
        }
        o.epi_threshold = epi_threshold.value_or(0.0);
        o.scannet = scannet;
        o.common = MakeEvaluation(methods, weights, max_keypoints, match_threshold, max_features,
                                  ratio, device, threads, ransac, ransac_threshold, seed,
                                  seeds, max_pairs, json, report, results, resume, progress);
        return RunEvaluation([&] { return EvaluatePose(o); });
      },
      py::arg("pairs"), py::arg("image_root"), py::kw_only(),
      py::arg("methods") = std::vector<std::string>{"rcm"},
      py::arg("weights") = std::vector<std::string>{}, py::arg("resize") = py::none(),
      py::arg("epi_threshold") = py::none(), py::arg("scannet") = false,
      py::arg("max_keypoints") = 2048, py::arg("match_threshold") = py::none(),
      py::arg("max_features") = 4096, py::arg("ratio") = 0.8f, py::arg("device") = "cpu",
      py::arg("threads") = py::none(), py::arg("ransac") = "ransac",
      py::arg("ransac_threshold") = py::none(), py::arg("seed") = 0, py::arg("seeds") = 1,
      py::arg("max_pairs") = 0,
      py::arg("json") = py::none(), py::arg("report") = py::none(), py::arg("results") = py::none(),
      py::arg("resume") = false, py::arg("progress") = false,
      "`rcm eval pose`: returns the dict its --json writes ({method: summary}).");
}
