#include "rcm/serve/match_service.h"

#include <gtest/gtest.h>

#include <chrono>
#include <future>
#include <thread>

#include "rcm/serve/serve_test_util.h"

namespace rcm {
namespace {

using testing::EncodePng;
using testing::FakeFactory;
using testing::FakeMatcherControl;
using testing::PngClaiming;
using testing::TexturedImage;

// The status and message of the RequestError `fn` throws; {0, ""} for none.
template <typename Fn>
std::pair<int, std::string> RequestErrorOf(Fn fn) {
  try {
    fn();
  } catch (const RequestError& e) {
    return {e.status(), e.what()};
  }
  return {0, ""};
}

MatchServiceOptions FakeOptions(FakeMatcherControl* control) {
  MatchServiceOptions o;
  o.methods = {MatcherMethod::kSift, MatcherMethod::kOrb};
  o.create_matcher = FakeFactory(control);
  return o;
}

MatchRequest PngPair() {
  MatchRequest r;
  r.method = MatcherMethod::kSift;
  r.image0 = EncodePng(TexturedImage(160, 120, 1));
  r.image1 = EncodePng(TexturedImage(160, 120, 2));
  return r;
}

TEST(ParseMatchFields, ReadsEveryField) {
  MatchServiceOptions o;
  o.methods = {MatcherMethod::kSift, MatcherMethod::kRcm};
  MatchRequest r;
  ParseMatchFields({{"method", "rcm"},
                    {"precision", "bf16"},
                    {"resize", "640"},
                    {"max_keypoints", "1024"},
                    {"match_threshold", "0.3"},
                    {"ransac", "fundamental"},
                    {"ransac_threshold", "1.5"}},
                   o, &r);
  EXPECT_EQ(r.method, MatcherMethod::kRcm);
  EXPECT_EQ(r.precision, Precision::kBFloat16);
  EXPECT_EQ(r.resize_long_side, 640);
  EXPECT_EQ(r.max_keypoints, 1024);
  EXPECT_FLOAT_EQ(*r.match_threshold, 0.3f);
  EXPECT_EQ(r.ransac, GeometryModel::kFundamental);
  EXPECT_DOUBLE_EQ(r.ransac_threshold, 1.5);

  MatchRequest d;
  ParseMatchFields({{"resize", "none"}}, o, &d);
  EXPECT_EQ(d.method, MatcherMethod::kSift) << "no method: the server's first";
  EXPECT_EQ(d.resize_long_side, 0);
  EXPECT_EQ(d.ransac, GeometryModel::kHomography);
}

TEST(ParseMatchFields, RefusesBadFieldsNamingThem) {
  MatchServiceOptions o;
  o.methods = {MatcherMethod::kSift};
  auto parse = [&](std::map<std::string, std::string> f) {
    return RequestErrorOf([&] {
      MatchRequest r;
      ParseMatchFields(f, o, &r);
    });
  };
  const std::pair<int, std::string> unknown = parse({{"path", "/etc/passwd"}});
  EXPECT_EQ(unknown.first, 400);
  EXPECT_NE(unknown.second.find("unknown field 'path'"), std::string::npos) << unknown.second;
  EXPECT_NE(parse({{"method", "rcm"}}).second.find("this server offers sift"), std::string::npos);
  EXPECT_NE(parse({{"method", "surf"}}).second.find("field 'method'"), std::string::npos);
  EXPECT_NE(parse({{"resize", "10"}}).second.find("from 32 to 2048"), std::string::npos);
  EXPECT_NE(parse({{"resize", "640px"}}).second.find("field 'resize'"), std::string::npos);
  EXPECT_NE(parse({{"max_keypoints", "0"}}).second.find("field 'max_keypoints'"),
            std::string::npos);
  EXPECT_NE(parse({{"match_threshold", "2"}}).second.find("from 0 to 1"), std::string::npos);
  EXPECT_NE(parse({{"match_threshold", "nan"}}).second.find("field 'match_threshold'"),
            std::string::npos);
  EXPECT_NE(parse({{"precision", "fp16"}}).second.find("fp32 or bf16"), std::string::npos);
  EXPECT_NE(parse({{"ransac", "affine"}}).second.find("none, homography or fundamental"),
            std::string::npos);
  EXPECT_EQ(parse({{"ransac_threshold", "-1"}}).first, 400);
}

TEST(MatchService, AnswersMatchesWithInliersAndTimings) {
  FakeMatcherControl control;
  MatchService service(FakeOptions(&control));
  MatchRequest r = PngPair();
  r.name0 = "a.png";
  const nlohmann::json a = service.Match(r, "r1");
  EXPECT_EQ(a["request_id"], "r1");
  EXPECT_EQ(a["method"], "sift");
  EXPECT_EQ(a["image0"], "a.png");
  EXPECT_EQ(a["size0"], nlohmann::json({160, 120}));
  ASSERT_EQ(a["num_matches"], 50);
  ASSERT_EQ(a["matches"].size(), 50u);
  EXPECT_EQ(a["matches"][0].size(), 5u);
  EXPECT_EQ(a["source_image"], 0);
  const nlohmann::json& g = a["ransac"];
  EXPECT_EQ(g["model"], "homography");
  EXPECT_TRUE(g["success"].get<bool>());
  EXPECT_EQ(g["num_inliers"], 40) << "the 40 shifted matches, not the 10 random ones";
  EXPECT_NEAR(g["matrix"][0][2].get<double>(), 10.0, 1e-3);
  EXPECT_NEAR(g["matrix"][1][2].get<double>(), 5.0, 1e-3);
  ASSERT_EQ(g["inliers"].size(), 50u);
  EXPECT_EQ(g["inliers"][0], 1);
  EXPECT_EQ(g["inliers"][49], 0);
  for (const char* t : {"queue_s", "decode_s", "match_s", "ransac_s", "total_s"}) {
    EXPECT_GE(a["timings"][t].get<double>(), 0.0) << t;
  }

  r.ransac = GeometryModel::kNone;
  const nlohmann::json none = service.Match(r, "r2");
  EXPECT_EQ(none["ransac"]["model"], "none");
  EXPECT_FALSE(none["ransac"].contains("inliers"));
}

TEST(MatchService, KeepsMatchersAndBuildsVariantsOnce) {
  FakeMatcherControl control;
  MatchServiceOptions o = FakeOptions(&control);
  o.methods = {MatcherMethod::kSift, MatcherMethod::kRcm};
  o.weights[MatcherMethod::kRcm] = "fake_rcm.safetensors";  // never opened by the fake
  o.max_cached_matchers = 1;
  MatchService service(o);
  EXPECT_EQ(control.created, 2) << "one per method at start";
  MatchRequest r = PngPair();
  service.Match(r, "a");
  r.match_threshold = 0.5f;  // SIFT does not read it: no new matcher
  service.Match(r, "b");
  EXPECT_EQ(control.created, 2);
  r.method = MatcherMethod::kRcm;
  service.Match(r, "c");  // RCM with another threshold: a variant
  EXPECT_EQ(control.created, 3);
  service.Match(r, "d");
  EXPECT_EQ(control.created, 3) << "kept";
  r.max_keypoints = 100;
  service.Match(r, "e");
  r.match_threshold = 0.5f;
  r.max_keypoints.reset();
  service.Match(r, "f");  // dropped from the cache of one, built again
  EXPECT_EQ(control.created, 5);
  EXPECT_EQ(service.Methods()["methods"][1]["weights"], "fake_rcm.safetensors");
}

TEST(MatchService, RefusesBadUploadsWithTheirStatus) {
  FakeMatcherControl control;
  MatchServiceOptions o = FakeOptions(&control);
  o.max_pixels = 1'000'000;
  MatchService service(o);
  auto match = [&](std::vector<std::uint8_t> image1) {
    MatchRequest r = PngPair();
    r.image1 = std::move(image1);
    return RequestErrorOf([&] { service.Match(r, "x"); });
  };
  EXPECT_EQ(match({}), std::make_pair(400, std::string("file 'image1' is empty (0 bytes)")));
  const auto text = match({'h', 'e', 'l', 'l', 'o', ' ', 'w', 'o', 'r', 'l', 'd', '!'});
  EXPECT_EQ(text.first, 415);
  EXPECT_NE(text.second.find("not an image"), std::string::npos) << text.second;
  const auto bomb = match(PngClaiming(20000, 20000));
  EXPECT_EQ(bomb.first, 413);
  EXPECT_NE(bomb.second.find("20000x20000 (400000000 pixels), more than the server's limit"),
            std::string::npos)
      << bomb.second;
  std::vector<std::uint8_t> truncated = EncodePng(TexturedImage(64, 64, 3));
  truncated.resize(truncated.size() / 2);
  const auto cut = match(truncated);
  EXPECT_EQ(cut.first, 400);
  EXPECT_NE(cut.second.find("truncated PNG"), std::string::npos) << cut.second;
  EXPECT_EQ(control.running, 0);
  MatchRequest rcm = PngPair();
  rcm.method = MatcherMethod::kRcm;
  const auto not_offered = RequestErrorOf([&] { service.Match(rcm, "z"); });
  EXPECT_EQ(not_offered.first, 400);
  EXPECT_NE(not_offered.second.find("rcm is not offered"), std::string::npos);
  // The service still answers.
  EXPECT_EQ(service.Match(PngPair(), "y")["num_matches"], 50);
}

TEST(MatchService, AnswersBusyWhenWorkersAndQueueAreFull) {
  FakeMatcherControl control;
  MatchServiceOptions o = FakeOptions(&control);
  o.workers = 1;
  o.queue = 1;
  o.retry_after_seconds = 3;
  MatchService service(o);
  control.Close();
  auto first = std::async(std::launch::async, [&] { return service.Match(PngPair(), "1"); });
  while (control.running < 1) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  auto second = std::async(std::launch::async, [&] { return service.Match(PngPair(), "2"); });
  while (service.Load()["waiting"] < 1) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const auto busy = RequestErrorOf([&] { service.Match(PngPair(), "3"); });
  EXPECT_EQ(busy.first, 503);
  EXPECT_NE(busy.second.find("busy (1 running, 1 waiting, queue of 1); try again in 3 s"),
            std::string::npos)
      << busy.second;
  control.Open();
  EXPECT_EQ(first.get()["num_matches"], 50);
  EXPECT_EQ(second.get()["num_matches"], 50);
  EXPECT_EQ(service.Load()["running"], 0);
  EXPECT_EQ(service.Match(PngPair(), "4")["num_matches"], 50) << "admitted again";
}

TEST(MatchService, RealSiftOnAShiftedImage) {
  MatchServiceOptions o;
  o.methods = {MatcherMethod::kSift};
  MatchService service(o);
  const cv::Mat big = TexturedImage(360, 280, 5);
  MatchRequest r;
  r.method = MatcherMethod::kSift;
  r.image0 = EncodePng(big(cv::Rect(0, 0, 320, 240)));
  r.image1 = EncodePng(big(cv::Rect(12, 7, 320, 240)));
  const nlohmann::json a = service.Match(r, "s");
  ASSERT_GT(a["num_matches"].get<int>(), 20);
  EXPECT_GT(a["ransac"]["num_inliers"].get<int>(), 0.8 * a["num_matches"].get<int>());
  EXPECT_NEAR(a["ransac"]["matrix"][0][2].get<double>(), -12.0, 0.5);
  EXPECT_NEAR(a["ransac"]["matrix"][1][2].get<double>(), -7.0, 0.5);
}

TEST(MatchServiceOptions, CheckNamesTheBadField) {
  MatchServiceOptions o;
  o.workers = 0;
  try {
    o.Check();
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("workers must be >= 1"), std::string::npos);
  }
  MatchServiceOptions twice;
  twice.methods = {MatcherMethod::kSift, MatcherMethod::kSift};
  EXPECT_THROW(twice.Check(), Error);
  EXPECT_EQ(ClientMessage(Error("[a.cc:12] check failed: x > 0: x must be positive")),
            "x must be positive");
}

}  // namespace
}  // namespace rcm
