// Error handling: exceptions that carry the source location and a message
// naming the offending file, key or shape. Checked at API edges.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace rcm {

// Every error raised by rcm. `what()` reads "[file.cc:123] message".
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

namespace internal {
[[noreturn]] inline void Throw(const char* file, int line, const std::string& message) {
  std::string f(file);
  const auto slash = f.find_last_of('/');
  if (slash != std::string::npos) f = f.substr(slash + 1);
  throw Error("[" + f + ":" + std::to_string(line) + "] " + message);
}

// Builds a message from stream-able parts: Concat("key ", name, " has shape ", s).
template <typename... Args>
std::string Concat(const Args&... args) {
  std::ostringstream os;
  (os << ... << args);
  return os.str();
}
}  // namespace internal
}  // namespace rcm

// RCM_THROW("weights file ", path, " is truncated")
#define RCM_THROW(...) ::rcm::internal::Throw(__FILE__, __LINE__, ::rcm::internal::Concat(__VA_ARGS__))

// RCM_CHECK(cond, "message parts", ...): throws rcm::Error when cond is false.
#define RCM_CHECK(cond, ...)                                                               \
  do {                                                                                     \
    if (!(cond)) {                                                                         \
      ::rcm::internal::Throw(__FILE__, __LINE__,                                           \
                             ::rcm::internal::Concat("check failed: " #cond ": ", ##__VA_ARGS__)); \
    }                                                                                      \
  } while (0)
