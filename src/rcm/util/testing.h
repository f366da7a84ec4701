// Test helpers shared by the suites: locating ../shared (parity fixtures and
// data), which CI names through the RCM_SHARED_DIR variable.
#pragma once

#include <gtest/gtest.h>

#include "rcm/util/check.h"

#include <cstdlib>
#include <filesystem>
#include <string>

#include <unistd.h>

namespace rcm::testing {

// The shared folder (parity/, data/, docs/), or "" when RCM_SHARED_DIR is unset.
inline std::filesystem::path SharedDir() {
  const char* dir = std::getenv("RCM_SHARED_DIR");
  return dir == nullptr ? std::filesystem::path() : std::filesystem::path(dir);
}

// A fresh temporary folder for one test.
inline std::filesystem::path TempDir(const std::string& name) {
  auto dir = std::filesystem::temp_directory_path() / ("rcm_test_" + name + "_" +
                                                       std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// A fixture with a fresh temporary folder per test (named after the test),
// removed afterwards; Dir("x") is a path inside it.
class TempDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Dir(const std::string& sub) const { return (dir_ / sub).string(); }
  std::filesystem::path dir_;
};

// The message of the rcm::Error `fn` throws, or "" when it throws none.
template <typename Fn>
std::string ErrorOf(Fn fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Runs fn and expects an rcm::Error whose message contains `part`.
template <typename Fn>
void ExpectError(Fn fn, const std::string& part) {
  try {
    fn();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos)
        << "\"" << e.what() << "\" does not mention \"" << part << "\"";
    return;
  }
  ADD_FAILURE() << "expected rcm::Error mentioning \"" << part << "\"";
}

}  // namespace rcm::testing

// Skips the current test unless RCM_SHARED_DIR points at the shared folder.
#define RCM_REQUIRE_SHARED_DIR()                                                        \
  do {                                                                                  \
    if (::rcm::testing::SharedDir().empty()) {                                          \
      GTEST_SKIP() << "RCM_SHARED_DIR is not set (CI sets it to ../shared); this test " \
                      "needs the parity fixtures or data there";                        \
    }                                                                                   \
    if (!std::filesystem::exists(::rcm::testing::SharedDir())) {                         \
      GTEST_SKIP() << "RCM_SHARED_DIR=" << ::rcm::testing::SharedDir()                  \
                   << " does not exist";                                                \
    }                                                                                   \
  } while (0)
