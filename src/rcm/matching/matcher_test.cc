#include "rcm/matching/matcher.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include "rcm/util/check.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

using testing::ErrorOf;

// Sets an environment variable for one scope.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const std::string& value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old, had_ = true;
    ::setenv(name, value.c_str(), 1);
  }
  ~ScopedEnv() { had_ ? ::setenv(name_, old_.c_str(), 1) : ::unsetenv(name_); }

 private:
  const char* name_;
  std::string old_;
  bool had_ = false;
};

TEST(MatcherTest, MethodNamesRoundTrip) {
  for (MatcherMethod m :
       {MatcherMethod::kRcm, MatcherMethod::kRcmLite, MatcherMethod::kSift, MatcherMethod::kOrb,
        MatcherMethod::kAkaze, MatcherMethod::kAlikeN, MatcherMethod::kAlikeL}) {
    EXPECT_EQ(ParseMatcherMethod(MatcherMethodName(m)), m);
  }
  EXPECT_EQ(MatcherMethodName(MatcherMethod::kRcmLite), "rcm-lite");
  EXPECT_EQ(MatcherMethodName(MatcherMethod::kAlikeN), "alike-n");
  EXPECT_EQ(ParseMatcherMethod("alike-l"), MatcherMethod::kAlikeL);
  EXPECT_NE(ErrorOf([] { ParseMatcherMethod("alike"); }).find("alike-n or alike-l"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { ParseMatcherMethod("surf"); }).find("unknown matcher method 'surf'"),
            std::string::npos);
  EXPECT_FALSE(ErrorOf([] { MatcherMethodName(static_cast<MatcherMethod>(99)); }).empty());
}

TEST(MatcherTest, CheckNamesTheBadField) {
  EXPECT_NO_THROW(MatcherOptions().Check());
  const auto error = [](const std::function<void(MatcherOptions&)>& edit) {
    MatcherOptions o;
    edit(o);
    return ErrorOf([&] { o.Check(); });
  };
  EXPECT_NE(error([](auto& o) { o.device = "gpu"; }).find("device"), std::string::npos);
  EXPECT_NE(error([](auto& o) { o.device = "cuda:"; }).find("device"), std::string::npos);
  EXPECT_EQ(error([](auto& o) { o.device = "cuda:1"; }), "");
  EXPECT_NE(error([](auto& o) { o.threads = -1; }).find("threads"), std::string::npos);
  EXPECT_NE(error([](auto& o) { o.max_keypoints = 0; }).find("max_keypoints"), std::string::npos);
  EXPECT_NE(error([](auto& o) { o.match_threshold = 1.5f; }).find("match_threshold"),
            std::string::npos);
  EXPECT_NE(error([](auto& o) { o.max_fine_std = -0.5f; }).find("max_fine_std"), std::string::npos);
  EXPECT_NE(error([](auto& o) { o.max_fine_std = NAN; }).find("max_fine_std"), std::string::npos);
  EXPECT_NE(error([](auto& o) { o.keypoint_threshold = -1.f; }).find("keypoint_threshold"),
            std::string::npos);
  EXPECT_NE(error([](auto& o) { o.resize_long_side = 8; }).find("resize_long_side"),
            std::string::npos);
  EXPECT_NE(error([](auto& o) { o.max_features = 0; }).find("max_features"), std::string::npos);
  EXPECT_NE(error([](auto& o) { o.ratio = 0.f; }).find("ratio"), std::string::npos);
}

TEST(MatcherTest, CreatesClassicalMatchers) {
  MatcherOptions options;
  for (MatcherMethod m : {MatcherMethod::kSift, MatcherMethod::kOrb, MatcherMethod::kAkaze}) {
    options.method = m;
    EXPECT_EQ(CreateMatcher(options)->Name(), MatcherMethodName(m));
  }
  options.max_features = -3;
  EXPECT_NE(ErrorOf([&] { CreateMatcher(options); }).find("max_features"), std::string::npos);
}

TEST(MatcherTest, DefaultWeightsFromModelsDir) {
  EXPECT_EQ(DefaultWeightsPath(MatcherMethod::kSift), "");
  const fs::path dir = testing::TempDir("models");
  std::ofstream(dir / "rcm_lite.safetensors") << "x";
  ScopedEnv env("RCM_MODELS_DIR", dir.string());
  EXPECT_EQ(DefaultWeightsPath(MatcherMethod::kRcmLite), (dir / "rcm_lite.safetensors").string());
  fs::remove_all(dir);
}

TEST(MatcherTest, MethodKinds) {
  for (MatcherMethod m : {MatcherMethod::kRcm, MatcherMethod::kRcmLite}) {
    EXPECT_TRUE(IsRcm(m) && !IsAlike(m) && TakesWeights(m));
  }
  for (MatcherMethod m : {MatcherMethod::kAlikeN, MatcherMethod::kAlikeL}) {
    EXPECT_TRUE(!IsRcm(m) && IsAlike(m) && TakesWeights(m));
  }
  for (MatcherMethod m : {MatcherMethod::kSift, MatcherMethod::kOrb, MatcherMethod::kAkaze}) {
    EXPECT_TRUE(!IsRcm(m) && !IsAlike(m) && !TakesWeights(m));
  }
}

TEST(MatcherTest, AlikeWeightsComeFromTheSharedFolder) {
  const fs::path dir = testing::TempDir("alike_shared");
  fs::create_directories(dir / "pretrained");
  std::ofstream(dir / "pretrained" / "alike-l.safetensors") << "x";
  ScopedEnv env("RCM_SHARED_DIR", dir.string());
  EXPECT_EQ(DefaultWeightsPath(MatcherMethod::kAlikeL),
            (dir / "pretrained" / "alike-l.safetensors").string());
  const std::string message = ErrorOf([] { DefaultWeightsPath(MatcherMethod::kAlikeN); });
  EXPECT_NE(message.find("ALIKE weights not found; pass --weights "
                         "../shared/pretrained/alike-n.safetensors"),
            std::string::npos)
      << message;
  MatcherOptions options;
  options.method = MatcherMethod::kAlikeL;  // the file found is no safetensors file
  EXPECT_NE(ErrorOf([&] { CreateMatcher(options); }).find("alike-l.safetensors"),
            std::string::npos);
  fs::remove_all(dir);
}

TEST(MatcherTest, MissingDefaultWeightsSayWhatToDo) {
  const fs::path dir = testing::TempDir("no_models");
  ScopedEnv env("RCM_MODELS_DIR", dir.string());
  // Both models are shipped (models/): this runs only where an install lacks them.
  const std::string message = ErrorOf([] { DefaultWeightsPath(MatcherMethod::kRcmLite); });
  if (message.empty())
    GTEST_SKIP() << "RCM-Lite weights are present: " << DefaultWeightsPath(MatcherMethod::kRcmLite);
  EXPECT_NE(message.find("the shipped weights are missing; pass --weights FILE"), std::string::npos);
  EXPECT_NE(message.find("rcm_lite.safetensors"), std::string::npos) << message;
  EXPECT_NE(message.find(dir.string()), std::string::npos) << message;
  MatcherOptions options;  // no weights: the factory asks for them first
  options.method = MatcherMethod::kRcmLite;
  EXPECT_NE(ErrorOf([&] { CreateMatcher(options); }).find("--weights FILE"), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace rcm
