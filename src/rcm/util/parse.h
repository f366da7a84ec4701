// Numbers from text fields (command-line values, HTTP form fields, weights'
// metadata): one parser so that every tool accepts and refuses the same strings.
#pragma once

#include <cctype>
#include <cmath>
#include <exception>
#include <optional>
#include <string>

namespace rcm {

// The whole number `value` spells in decimal, with an optional sign;
// nullopt for anything else: empty, spaces (leading or trailing), a
// fraction, trailing characters, or beyond long long.
inline std::optional<long long> ParseWholeNumber(const std::string& value) {
  if (value.empty() || std::isspace(static_cast<unsigned char>(value[0]))) return std::nullopt;
  std::size_t used = 0;
  long long n = 0;
  try {
    n = std::stoll(value, &used);
  } catch (const std::exception&) {
    return std::nullopt;
  }
  if (used != value.size()) return std::nullopt;
  return n;
}

// The finite number `value` spells (decimal or exponent form); nullopt for
// anything else, as ParseWholeNumber.
inline std::optional<double> ParseNumber(const std::string& value) {
  if (value.empty() || std::isspace(static_cast<unsigned char>(value[0]))) return std::nullopt;
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(value, &used);
  } catch (const std::exception&) {
    return std::nullopt;
  }
  if (used != value.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

}  // namespace rcm
