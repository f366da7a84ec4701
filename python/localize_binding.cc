// rcm.localize and rcm.eval_localize: `rcm localize` and `rcm eval localize`
// in this process (rcm/localization/).
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <iostream>
#include <optional>
#include <string>

#include "python/binding_util.h"
#include "rcm/localization/localization_evaluation.h"
#include "rcm/localization/localizer.h"

namespace py = pybind11;

namespace rcm {

namespace {

py::dict QueryDict(const QueryLocalization& q) {
  py::dict d;
  d["name"] = q.name;
  d["localized"] = q.localized;
  if (q.localized) {
    const auto r = RotationToQuaternion(q.pose.R);
    d["qvec"] = py::make_tuple(r[0], r[1], r[2], r[3]);
    d["tvec"] = py::make_tuple(q.pose.t[0], q.pose.t[1], q.pose.t[2]);
  } else {
    d["failure"] = q.failure;
  }
  d["retrieved"] = q.retrieved;
  d["matches"] = q.matches;
  d["correspondences"] = q.correspondences;
  d["refined"] = q.refined;
  d["inliers"] = q.inliers;
  d["refinement_views"] = q.refinement_views;
  d["refinement_pairs"] = q.refinement_pairs;
  d["seconds"] = q.seconds;
  d["retried_full_size"] = q.retried_full_size;
  d["stages"] = py::dict(py::arg("retrieval") = q.stages.retrieval,
                         py::arg("extraction") = q.stages.extraction,
                         py::arg("matching") = q.stages.matching,
                         py::arg("alignment") = q.stages.alignment,
                         py::arg("pose") = q.stages.pose);
  return d;
}

}  // namespace

void DefLocalizeFunctions(py::module_& m) {
  m.def(
      "localize",
      [](const std::string& map, std::optional<std::string> map_images, const std::string& queries,
         const std::string& output, std::optional<std::string> query_images,
         std::optional<std::string> camera, std::optional<std::string> pairs, int retrieval,
         const std::string& retrieval_descriptor,
         const std::string& method, std::optional<std::string> weights, const py::object& resize,
         const std::string& correspondences, double snap_radius, const std::string& refine,
         const std::string& pose_refinement, const std::string& view_pairs, double max_error,
         int min_inliers, uint64_t seed, int threads, bool retry_full_size,
         bool resume, bool overwrite, bool progress) {
        LocalizeOptions o;
        CheckFileExists(map, "map folder");
        CheckFileExists(queries, "queries");
        o.map = map;
        o.map_images = map_images.value_or("");  // none: the folder an rcm sfm map recorded
        o.queries = queries;
        o.output = output;
        o.query_images = query_images.value_or("");
        o.camera = camera.value_or("");
        o.pairs = pairs.value_or("");
        o.retrieval = retrieval;
        o.retrieval_options.descriptor = retrieval_descriptor;
        o.method = method;
        if (weights) {
          CheckFileExists(*weights, "weights file");
          o.matcher.weights = *weights;
        }
        // "auto": LocalizeOptions' default (RCM at kRcmLocalizeLongSide); None:
        // the photos' own size; N > 0: that long side.
        if (resize.is_none()) {
          o.match_long_side = 0;
        } else if (py::isinstance<py::str>(resize)) {
          if (resize.cast<std::string>() != "auto") {
            throw py::value_error("resize must be 'auto', None or a long side > 0, got '" +
                                  resize.cast<std::string>() + "'");
          }
        } else {
          const int side = resize.cast<int>();
          if (side <= 0) throw py::value_error("resize must be 'auto', None or a long side > 0");
          o.match_long_side = side;
        }
        o.correspondences = correspondences;
        o.snap_radius = snap_radius;
        o.refine = refine;
        o.pose_refinement = pose_refinement;
        o.view_pairs = view_pairs;
        o.pose.max_reprojection_error = max_error;
        o.pose.min_inliers = min_inliers;
        o.pose.seed = seed;
        o.matcher.threads = threads;
        o.retry_full_size = retry_full_size;
        o.resume = resume;
        o.overwrite = overwrite;
        o.progress = progress ? &std::cerr : nullptr;
        AsValueError([&] {
          o.Check();
          return 0;
        });
        LocalizeResult r;
        {
          py::gil_scoped_release release;
          r = Localize(o);
        }
        py::list list;
        for (const auto& q : r.queries) list.append(QueryDict(q));
        py::dict d;
        d["localized"] = r.localized;
        d["queries"] = list;
        d["map_images"] = r.map_images;
        d["map_points"] = r.map_points;
        d["results"] = output;
        d["log"] = r.log.string();
        return d;
      },
      py::arg("map"), py::kw_only(), py::arg("map_images") = py::none(), py::arg("queries"), py::arg("output"),
      py::arg("query_images") = py::none(), py::arg("camera") = py::none(),
      py::arg("pairs") = py::none(), py::arg("retrieval") = LocalizeOptions().retrieval,
      py::arg("retrieval_descriptor") = "vlad", py::arg("method") = "rcm",
      py::arg("weights") = py::none(), py::arg("resize") = "auto",
      py::arg("correspondences") = "snap", py::arg("snap_radius") = 3.0,
      py::arg("refine") = "auto", py::arg("pose_refinement") = LocalizeOptions().pose_refinement,
      py::arg("view_pairs") = LocalizeOptions().view_pairs,
      py::arg("max_error") = 4.0, py::arg("min_inliers") = 12,
      py::arg("seed") = 0, py::arg("threads") = 0,
      py::arg("retry_full_size") = LocalizeOptions().retry_full_size, py::arg("resume") = false,
      py::arg("overwrite") = false, py::arg("progress") = false,
      "`rcm localize`: locates query photos in a map (an rcm sfm output); writes hloc's results "
      "file OUTPUT and its log, and returns a dict with one entry per query.");

  m.def(
      "eval_localize",
      [](const std::string& results, const std::string& ground_truth,
         std::optional<std::string> map) {
        CheckFileExists(results, "results file");
        CheckFileExists(ground_truth, "ground-truth cameras");
        LocalizationEvaluationOptions o;
        o.map = map.value_or("");
        LocalizationEvaluation e;
        {
          py::gil_scoped_release release;
          e = EvaluateLocalization(results, ground_truth, o);
        }
        return JsonToPython(ToJson(e));
      },
      py::arg("results"), py::arg("ground_truth"), py::kw_only(), py::arg("map") = py::none(),
      "`rcm eval localize`: returns the dict its --json writes (recall per threshold, medians).");
}

}  // namespace rcm
