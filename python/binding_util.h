// Helpers shared by the pybind11 sources of rcm._rcm (rcm_module.cc, matcher_binding.cc,
// localize_binding.cc, sfm_binding.cc,
// adapt_binding.cc): rcm::Error as ValueError, missing files as
// FileNotFoundError, JSON as Python objects.
#pragma once

#include <pybind11/pybind11.h>

#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "rcm/util/check.h"

namespace rcm {

[[noreturn]] inline void ThrowFileNotFound(const std::string& what) {
  PyErr_SetString(PyExc_FileNotFoundError, what.c_str());
  throw pybind11::error_already_set();
}

// Runs `fn`, turning rcm::Error into ValueError (for option checks).
template <typename Fn>
auto AsValueError(Fn fn) {
  try {
    return fn();
  } catch (const Error& e) {
    throw pybind11::value_error(e.what());
  }
}

inline void CheckFileExists(const std::string& path, const char* what) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    ThrowFileNotFound(std::string(what) + " " + path + " does not exist");
  }
}

// A JSON value as the Python object json.loads makes of it.
inline pybind11::object JsonToPython(const nlohmann::ordered_json& j) {
  return pybind11::module_::import("json").attr("loads")(j.dump());
}

// Defines rcm.Matcher and rcm.Matches (matcher_binding.cc).
void DefMatcherClasses(pybind11::module_& m);

// Defines rcm.localize and rcm.eval_localize (localize_binding.cc).
void DefLocalizeFunctions(pybind11::module_& m);

// Defines rcm.sfm, rcm.distributed's steps of it and rcm.eval_sfm (sfm_binding.cc).
void DefSfmFunctions(pybind11::module_& m);

// Defines rcm.adapt (adapt_binding.cc).
void DefAdaptFunction(pybind11::module_& m);

}  // namespace rcm
