// rcm.Matcher and rcm.Matches: the matcher `rcm match` builds (CreateMatcher),
// numpy images in, numpy matches out. Split from rcm_module.cc (the module's
// other functions: evaluation, sfm); errors as binding_util.h says.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "python/binding_util.h"
#include "rcm/io/image.h"
#include "rcm/matching/matcher.h"
#include "rcm/matching/scale_search.h"
#include "rcm/util/check.h"

namespace py = pybind11;

namespace rcm {
namespace {

// A str or os.PathLike as a path, or nullopt.
std::optional<std::string> AsPath(const py::handle& h) {
  if (py::isinstance<py::str>(h)) return h.cast<std::string>();
  if (py::hasattr(h, "__fspath__")) return h.attr("__fspath__")().cast<std::string>();
  return std::nullopt;
}

// An image argument: a path (read as `rcm match` reads it for `method`: grey,
// or colour for ALIKE) or a numpy array, uint8 or float32 in [0, 1], H×W,
// H×W×1 or H×W×3 (BGR). Copied into a cv::Mat that owns its pixels (so the
// GIL can be released afterwards).
cv::Mat ToImage(const py::handle& h, const char* name, MatcherMethod method) {
  if (const auto path = AsPath(h)) {
    CheckFileExists(*path, "image");
    return ReadImageForMethod(*path, method);
  }
  if (!py::isinstance<py::array>(h)) {
    throw py::value_error(std::string(name) + " must be a numpy array or a path, got " +
                          py::str(py::type::of(h)).cast<std::string>());
  }
  const auto a = py::reinterpret_borrow<py::array>(h);
  if (a.ndim() != 2 && a.ndim() != 3) {
    throw py::value_error(std::string(name) + " must be H×W or H×W×C, got " +
                          std::to_string(a.ndim()) + " dimensions");
  }
  const int64_t rows = a.shape(0), cols = a.shape(1), ch = a.ndim() == 3 ? a.shape(2) : 1;
  if (ch != 1 && ch != 3) {
    throw py::value_error(std::string(name) + " must have 1 or 3 channels (gray or BGR), got " +
                          std::to_string(ch));
  }
  if (rows == 0 || cols == 0) throw py::value_error(std::string(name) + " is empty");
  const bool u8 = a.dtype().is(py::dtype::of<uint8_t>());
  const bool f32 = a.dtype().is(py::dtype::of<float>());
  if (!u8 && !f32) {
    throw py::value_error(std::string(name) + " must be uint8 or float32, got " +
                          py::str(a.dtype()).cast<std::string>());
  }
  cv::Mat out(static_cast<int>(rows), static_cast<int>(cols), ch == 3 ? CV_8UC3 : CV_8UC1);
  if (u8) {
    const auto c = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>::ensure(a);
    std::memcpy(out.data, c.data(), static_cast<size_t>(rows * cols * ch));
  } else {
    const auto c = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
    const float* p = c.data();
    for (int64_t i = 0; i < rows * cols * ch; ++i) {
      if (!(p[i] >= 0.f && p[i] <= 1.f)) {
        throw py::value_error(std::string(name) +
                              ": float32 images must hold values in [0, 1] (found " +
                              std::to_string(p[i]) + ")");
      }
      out.data[i] = static_cast<uint8_t>(std::lround(p[i] * 255.f));
    }
  }
  return out;
}

py::array_t<float> PointsArray(const std::vector<Point2f>& points) {
  py::array_t<float> a({static_cast<py::ssize_t>(points.size()), static_cast<py::ssize_t>(2)});
  auto m = a.mutable_unchecked<2>();
  for (size_t i = 0; i < points.size(); ++i) {
    m(i, 0) = points[i].x;
    m(i, 1) = points[i].y;
  }
  return a;
}

// What .match returns: numpy copies of one Matches.
struct PyMatches {
  py::array_t<float> points0, points1, confidence, keypoints;
  bool switched = false;
  float switch_probability = 0.f;
  double zoom = 1.0;
  int quarter_turns = 0;
};

PyMatches ToPython(const Matches& m) {
  PyMatches p;
  p.points0 = PointsArray(m.points0);
  p.points1 = PointsArray(m.points1);
  p.confidence = py::array_t<float>(static_cast<py::ssize_t>(m.confidence.size()),
                                    m.confidence.data());
  p.keypoints = PointsArray(m.source_keypoints);
  p.switched = m.switched;
  p.switch_probability = m.switch_probability;
  p.zoom = m.zoom;
  p.quarter_turns = m.quarter_turns;
  return p;
}

// Matcher options from the Python arguments (ValueError on bad ones).
MatcherOptions MakeOptions(const std::string& method, std::optional<std::string> weights,
                           int max_keypoints, std::optional<float> match_threshold,
                           std::optional<int> resize, const std::string& device,
                           std::optional<int> threads, const std::string& precision,
                           std::optional<float> max_fine_std,
                           std::optional<std::string> scale_search, int scale_search_below,
                           std::optional<float> zoom_gap,
                           std::optional<std::array<float, 2>> source_offset,
                           std::optional<float> epipolar_band,
                           std::optional<float> peak_ratio,
                           std::optional<int> rotation_search_below) {
  MatcherOptions o;
  o.rotation_search_below = rotation_search_below;
  o.max_fine_std = max_fine_std;
  o.epipolar_band = epipolar_band;
  o.peak_ratio = peak_ratio;
  o.zoom_gap = zoom_gap;
  o.source_offset = source_offset;
  if (scale_search) {
    o.scale_search = AsValueError([&] { return ParseScaleFactors(*scale_search); });
  }
  o.scale_search_below = scale_search_below;
  o.method = AsValueError([&] { return ParseMatcherMethod(method); });
  o.precision = AsValueError([&] { return ParsePrecision(precision); });
  o.max_keypoints = max_keypoints;
  o.match_threshold = match_threshold;
  if (resize) {
    if (*resize <= 0) throw py::value_error("resize must be a positive long side, or None");
    o.resize_long_side = *resize;
  }
  o.device = device;
  if (threads) {
    if (*threads <= 0) throw py::value_error("threads must be >= 1, or None");
    o.threads = *threads;
  }
  AsValueError([&] {
    o.Check();
    return 0;
  });
  const bool learned = TakesWeights(o.method);
  if (weights && !learned) throw py::value_error("method " + method + " takes no weights");
  if (weights) {
    CheckFileExists(*weights, "weights file");
    o.weights = *weights;
  } else if (learned) {
    try {
      o.weights = DefaultWeightsPath(o.method);
    } catch (const Error& e) {
      ThrowFileNotFound(e.what());
    }
  }
  return o;
}

// One matcher; calls from several threads are serialised by a mutex (the
// network keeps reusable workspaces), with the GIL released while matching.
class PyMatcher {
 public:
  explicit PyMatcher(const MatcherOptions& options)
      : options_(options), matcher_(CreateMatcher(options)) {}

  PyMatches Match(const py::handle& image0, const py::handle& image1) {
    const cv::Mat a = ToImage(image0, "image0", options_.method);
    const cv::Mat b = ToImage(image1, "image1", options_.method);
    Matches m;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      m = matcher_->Match(a, b);
    }
    return ToPython(m);
  }

  const MatcherOptions& options() const { return options_; }
  std::string name() const { return matcher_->Name(); }

 private:
  MatcherOptions options_;
  std::unique_ptr<Matcher> matcher_;
  std::mutex mutex_;
};


}  // namespace

void DefMatcherClasses(py::module_& m) {
  py::class_<PyMatches>(m, "Matches",
                        "Matches of one pair, in pixels of the images as given (pixel centres "
                        "at integer coordinates)")
      .def_readonly("points0", &PyMatches::points0, "N×2 float32: (x, y) in image 0")
      .def_readonly("points1", &PyMatches::points1, "N×2 float32: (x, y) in image 1")
      .def_readonly("confidence", &PyMatches::confidence, "N float32 in [0, 1]")
      .def_readonly("keypoints", &PyMatches::keypoints,
                    "K×2 float32: the source image's keypoints (image 1's when switched)")
      .def_readonly("switched", &PyMatches::switched,
                    "RCM: whether the view switcher made image 1 the source")
      .def_readonly("switch_probability", &PyMatches::switch_probability)
      .def_readonly("zoom", &PyMatches::zoom,
                    "The overlap zoom's enlargement of the target crop the matches come from "
                    "(zoom_gap); 1.0: the images as given")
      .def_readonly("quarter_turns", &PyMatches::quarter_turns,
                    "The rotation search's turn of image 1 the matches come from, quarter turns "
                    "counter-clockwise (rotation_search_below); their points are in image 1 as "
                    "given. 0: image 1 as given")
      .def("__len__", [](const PyMatches& p) { return p.points0.shape(0); })
      .def("__repr__", [](const PyMatches& p) {
        return "<rcm.Matches " + std::to_string(p.points0.shape(0)) + " matches, " +
               (p.switched ? "switched" : "not switched") + ">";
      });

  py::class_<PyMatcher>(m, "Matcher",
                        "A matcher: RCM / RCM-Lite (default: the shipped model), OpenCV's "
                        "SIFT / ORB / AKAZE with a ratio test, or ALIKE-N / ALIKE-L with mutual "
                        "nearest neighbours (method=\"alike-l\"; weights default to "
                        "$RCM_SHARED_DIR/pretrained/alike-l.safetensors), as `rcm match` builds "
                        "them. One "
                        "matcher may be used from several threads; calls run one at a time. "
                        "threads=None leaves LibTorch's thread count as it is: its default is "
                        "one per physical core as LibTorch counts them, which can be fewer than "
                        "the CPUs (1 on some 2-core virtual machines); threads=os.cpu_count() "
                        "uses them all, as the rcm tools do by default.")
      .def(py::init([](std::optional<std::string> weights, int max_keypoints,
                       std::optional<float> match_threshold, std::optional<int> resize,
                       const std::string& device, std::optional<int> threads,
                       const std::string& method, const std::string& precision,
                       std::optional<float> max_fine_std, std::optional<std::string> scale_search,
                       int scale_search_below, std::optional<float> zoom_gap,
                       std::optional<std::array<float, 2>> source_offset,
                       std::optional<float> epipolar_band, std::optional<float> peak_ratio,
                       std::optional<int> rotation_search_below) {
             return std::make_unique<PyMatcher>(MakeOptions(
                 method, weights, max_keypoints, match_threshold, resize, device, threads,
                 precision, max_fine_std, scale_search, scale_search_below, zoom_gap,
                 source_offset, epipolar_band, peak_ratio, rotation_search_below));
           }),
           py::arg("weights") = py::none(), py::arg("max_keypoints") = 2048,
           py::arg("match_threshold") = py::none(), py::arg("resize") = py::none(),
           py::arg("device") = "cpu", py::arg("threads") = py::none(), py::arg("method") = "rcm",
           py::arg("precision") = "fp32", py::arg("max_fine_std") = py::none(),
           py::arg("scale_search") = py::none(), py::arg("scale_search_below") = 0,
           py::arg("zoom_gap") = py::none(), py::arg("source_offset") = py::none(),
           py::arg("epipolar_band") = py::none(), py::arg("peak_ratio") = py::none(),
           py::arg("rotation_search_below") = py::none())
      .def("match", &PyMatcher::Match, py::arg("image0"), py::arg("image1"),
           "Match two images: numpy arrays (uint8 or float32 in [0, 1]; H×W gray or H×W×3 BGR) "
           "or paths. Returns rcm.Matches.")
      .def_property_readonly(
          "method", [](const PyMatcher& p) { return MatcherMethodName(p.options().method); })
      .def_property_readonly("weights", [](const PyMatcher& p) { return p.options().weights; })
      .def_property_readonly(
          "max_fine_std", [](const PyMatcher& p) { return p.options().max_fine_std; },
          "The bound given, or None: the weights' own calibrated bound, else every match")
      .def_property_readonly("precision",
                             [](const PyMatcher& p) { return PrecisionName(p.options().precision); })
      .def_property_readonly(
          "scale_search", [](const PyMatcher& p) { return p.options().scale_search; },
          "The scale search's factors (scale_search='2,4' as rcm match --scale-search; "
          "empty: one pass)")
      .def_property_readonly(
          "scale_search_below", [](const PyMatcher& p) { return p.options().scale_search_below; },
          "With scale_search: search only when the plain pass keeps fewer matches (0: always)")
      .def_property_readonly(
          "zoom_gap", [](const PyMatcher& p) { return p.options().zoom_gap; },
          "The overlap zoom's scale gap given (zoom_gap=2 as rcm match --zoom-gap; 0: off), "
          "or None: the weights' own setting")
      .def_property_readonly(
          "source_offset", [](const PyMatcher& p) { return p.options().source_offset; },
          "The source offset given, (even, odd) px (source_offset=(0, 0): the points as "
          "detected, as rcm match --source-offset none), or None: the weights' own")
      .def_property_readonly(
          "epipolar_band", [](const PyMatcher& p) { return p.options().epipolar_band; },
          "The epipolar-guided pass's band given, network px (epipolar_band=8 as rcm match "
          "--epipolar-band 8; 0: off), or None: the weights' own setting")
      .def_property_readonly(
          "peak_ratio", [](const PyMatcher& p) { return p.options().peak_ratio; },
          "The assignment's ratio test given (peak_ratio=0.8 as rcm match --peak-ratio 0.8; "
          "1: off), or None: the weights' own setting")
      .def_property_readonly(
          "rotation_search_below",
          [](const PyMatcher& p) { return p.options().rotation_search_below; },
          "The rotation search's gate given, epipolar inliers (rotation_search_below=50 as rcm "
          "match --rotation-search-below 50; 0: off), or None: the weights' own setting")
      .def("__repr__", [](const PyMatcher& p) {
        return "<rcm.Matcher " + MatcherMethodName(p.options().method) +
               (p.options().weights.empty() ? "" : " " + p.options().weights) + ">";
      });

}

}  // namespace rcm
