// rcm.adapt: `rcm adapt MAP` in this process (rcm/adapt/adapt.h): the shipped
// RCM fine-tuned on an rcm sfm map's own photos and kept in the map only when
// its rule says so (docs/localization.md, "rcm adapt"; experimental).
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <iostream>
#include <optional>
#include <string>

#include "python/binding_util.h"
#include "rcm/adapt/adapt.h"

namespace py = pybind11;

namespace rcm {

void DefAdaptFunction(py::module_& m) {
  m.def(
      "adapt",
      [](const std::string& map, std::optional<std::string> map_images, const std::string& method,
         std::optional<std::string> weights, double minutes, std::optional<std::string> photos,
         double held_share, const std::string& rule, double alpha, bool force, bool progress) {
        CheckFileExists(map, "map folder");
        if (weights) CheckFileExists(*weights, "weights file");
        if (photos) CheckFileExists(*photos, "photo pack");
        AdaptOptions o;
        o.map = map;
        o.map_images = map_images.value_or("");
        o.method = method;
        o.weights = weights.value_or("");
        o.minutes = minutes;
        o.photos = photos.value_or("");
        o.split.held_share = held_share;
        o.rule = rule;
        o.alpha = alpha;
        o.force = force;
        o.progress = progress ? &std::cerr : nullptr;
        AsValueError([&] {
          o.Check();
          return 0;
        });
        AdaptResult r;
        {
          py::gil_scoped_release release;
          r = AdaptToMap(o);
        }
        return JsonToPython(ToJson(r));
      },
      py::arg("map"), py::kw_only(), py::arg("map_images") = py::none(),
      py::arg("method") = "rcm", py::arg("weights") = py::none(), py::arg("minutes") = 10.0,
      py::arg("photos") = py::none(), py::arg("held_share") = 0.25,
      py::arg("rule") = "localize", py::arg("alpha") = 0.5, py::arg("force") = false,
      py::arg("progress") = false,
      "`rcm adapt MAP` (experimental): fine-tunes the weights on the map's own photos for "
      "`minutes`, judges them by its rule (rule='localize': the held-aside images localised in "
      "the map of the others; 'pairs': pose AUC on pairs with a held-aside image) and writes "
      "them to MAP/adapted_rcm.safetensors only if they pass; returns MAP/adapt/report.json's "
      "dict (kept, decision, the figures).");
}

}  // namespace rcm
