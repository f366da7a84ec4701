#include "rcm/serve/http_server.h"

#include <httplib.h>

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <future>
#include <thread>

#include <nlohmann/json.hpp>

#include "rcm/serve/match_service.h"
#include "rcm/serve/serve_test_util.h"
#include "rcm/util/testing.h"

namespace rcm {
namespace {

using testing::EncodePng;
using testing::FakeFactory;
using testing::FakeMatcherControl;
using testing::PngClaiming;
using testing::TexturedImage;

std::string Bytes(const std::vector<std::uint8_t>& b) { return std::string(b.begin(), b.end()); }

// A server on a free port of 127.0.0.1 with fake SIFT and ORB matchers (or
// real ones), listening on its own thread for the test's duration.
class ServerTest : public testing::TempDirTest {
 protected:
  void Start(bool real = false, int workers = 1, int queue = 2) {
    MatchServiceOptions s;
    s.methods = {MatcherMethod::kSift, MatcherMethod::kOrb};
    s.workers = workers;
    s.queue = queue;
    s.max_pixels = 4'000'000;
    if (!real) s.create_matcher = FakeFactory(&control_);
    service_ = std::make_unique<MatchService>(s);
    HttpServerOptions h;
    h.port = 0;
    h.max_upload_bytes = 2 << 20;
    h.read_timeout_seconds = 1;
    h.write_timeout_seconds = 1;
    const std::string a = Dir("a.png"), b = Dir("b.png");
    std::ofstream(a, std::ios::binary) << Bytes(EncodePng(TexturedImage(64, 48, 1)));
    std::ofstream(b, std::ios::binary) << Bytes(EncodePng(TexturedImage(64, 48, 2)));
    h.examples = {{"test pair", a, b}};
    h.log = &log_;
    server_ = std::make_unique<HttpServer>(*service_, h);
    thread_ = std::thread([this] { server_->Listen(); });
    client_ = std::make_unique<httplib::Client>("127.0.0.1", server_->Port());
    client_->set_read_timeout(30, 0);
    // Ready when it answers.
    for (int i = 0; i < 500 && !client_->Get("/healthz"); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
  void TearDown() override {
    control_.Open();
    if (server_) server_->Stop();
    if (thread_.joinable()) thread_.join();
    testing::TempDirTest::TearDown();
  }

  static httplib::MultipartFormDataItems Pair(const std::string& method = "sift") {
    return {{"image0", Bytes(EncodePng(TexturedImage(160, 120, 1))), "left.png", "image/png"},
            {"image1", Bytes(EncodePng(TexturedImage(160, 120, 2))), "right.png", "image/png"},
            {"method", method, "", ""}};
  }
  // POST /api/match; expects status and a JSON error containing `part`.
  void ExpectRefused(const httplib::MultipartFormDataItems& items, int status,
                     const std::string& part) {
    const auto res = client_->Post("/api/match", items);
    ASSERT_TRUE(res) << httplib::to_string(res.error());
    EXPECT_EQ(res->status, status) << res->body;
    const nlohmann::json body = nlohmann::json::parse(res->body);
    EXPECT_EQ(body["status"], status);
    EXPECT_NE(body["error"].get<std::string>().find(part), std::string::npos) << res->body;
    EXPECT_FALSE(body["request_id"].get<std::string>().empty());
  }
  void ExpectAlive() {
    const auto res = client_->Get("/healthz");
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200);
  }

  FakeMatcherControl control_;
  std::unique_ptr<MatchService> service_;
  std::unique_ptr<HttpServer> server_;
  std::unique_ptr<httplib::Client> client_;
  std::thread thread_;
  std::ostringstream log_;
};

TEST_F(ServerTest, ServesThePageHealthAndMethods) {
  Start();
  EXPECT_EQ(server_->Url(), "http://127.0.0.1:" + std::to_string(server_->Port()) + "/");
  const auto page = client_->Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->body.find("<title>rcm serve"), std::string::npos);
  EXPECT_EQ(page->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_NE(page->get_header_value("Content-Security-Policy").find("default-src 'self'"),
            std::string::npos);
  const auto js = client_->Get("/app.js");
  ASSERT_TRUE(js);
  EXPECT_EQ(js->get_header_value("Content-Type"), "text/javascript; charset=utf-8");
  EXPECT_NE(js->body.find("/api/match"), std::string::npos);
  EXPECT_EQ(client_->Get("/openapi.yaml")->status, 200);

  const auto health = client_->Get("/healthz");
  EXPECT_EQ(nlohmann::json::parse(health->body)["status"], "ok");
  EXPECT_FALSE(health->get_header_value("X-Request-Id").empty());
  const nlohmann::json methods = nlohmann::json::parse(client_->Get("/api/methods")->body);
  EXPECT_EQ(methods["methods"][0]["name"], "sift");
  EXPECT_EQ(methods["methods"][1]["name"], "orb");
  EXPECT_EQ(methods["max_upload_bytes"], 2 << 20);

  const nlohmann::json ex = nlohmann::json::parse(client_->Get("/api/examples")->body);
  ASSERT_EQ(ex["examples"].size(), 1u);
  EXPECT_EQ(ex["examples"][0]["images"][1], "b.png");
  const auto image = client_->Get("/api/examples/0/1");
  EXPECT_EQ(image->status, 200);
  EXPECT_EQ(image->get_header_value("Content-Type"), "image/png");
  EXPECT_EQ(image->body, Bytes(EncodePng(TexturedImage(64, 48, 2))));
  const auto missing = client_->Get("/api/examples/7/0");
  EXPECT_EQ(missing->status, 404);
  EXPECT_NE(missing->body.find("no example pair 7"), std::string::npos);
}

TEST_F(ServerTest, MatchesARealPairWithSift) {
  Start(/*real=*/true);
  const cv::Mat big = TexturedImage(360, 280, 5);
  const httplib::MultipartFormDataItems items = {
      {"image0", Bytes(EncodePng(big(cv::Rect(0, 0, 320, 240)))), "a.png", "image/png"},
      {"image1", Bytes(EncodePng(big(cv::Rect(12, 7, 320, 240)))), "b.png", "image/png"},
      {"method", "sift", "", ""},
      {"ransac", "homography", "", ""}};
  const auto res = client_->Post("/api/match", items);
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(res->get_header_value("Content-Type"), "application/json");
  EXPECT_EQ(res->get_header_value("Server-Timing").rfind("total;dur=", 0), 0u);
  const nlohmann::json a = nlohmann::json::parse(res->body);
  EXPECT_EQ(a["request_id"], res->get_header_value("X-Request-Id"));
  EXPECT_EQ(a["image1"], "b.png");
  ASSERT_GT(a["num_matches"].get<int>(), 20);
  EXPECT_GT(a["ransac"]["num_inliers"].get<int>(), 0.8 * a["num_matches"].get<int>());
  // Matches in the given images' pixels: image1 = image0 shifted by (-12, -7).
  const auto& m = a["matches"][0];
  if (a["ransac"]["inliers"][0] == 1) {
    EXPECT_NEAR(m[0].get<double>() - 12, m[2].get<double>(), 3.0);
  }
  // The log line is written after the answer is sent: read it once the
  // server has stopped and joined its threads.
  server_->Stop();
  thread_.join();
  EXPECT_NE(log_.str().find(a["request_id"].get<std::string>() + " POST /api/match 200"),
            std::string::npos)
      << log_.str();
}

TEST_F(ServerTest, RefusesBadRequestsWithJsonErrors) {
  Start();
  httplib::MultipartFormDataItems one = Pair();
  one.erase(one.begin() + 1);
  ExpectRefused(one, 400, "missing file field 'image1'");
  httplib::MultipartFormDataItems twice = Pair();
  twice.push_back(twice[0]);
  ExpectRefused(twice, 400, "file field 'image0' is given twice");
  ExpectRefused(Pair("rcm"), 400, "this server offers sift, orb");
  httplib::MultipartFormDataItems unknown = Pair();
  unknown.push_back({"output", "/tmp/x.txt", "", ""});
  ExpectRefused(unknown, 400, "unknown field 'output'");
  httplib::MultipartFormDataItems bad_value = Pair();
  bad_value.push_back({"resize", "99999", "", ""});
  ExpectRefused(bad_value, 400, "field 'resize'");
  httplib::MultipartFormDataItems html = Pair();
  html[1].content_type = "text/html";
  ExpectRefused(html, 415, "Content-Type 'text/html'");
  httplib::MultipartFormDataItems not_image = Pair();
  not_image[1].content = "GIF89a not really";
  ExpectRefused(not_image, 415, "not an image");
  httplib::MultipartFormDataItems bomb = Pair();
  bomb[1].content = Bytes(PngClaiming(30000, 30000));
  ExpectRefused(bomb, 413, "more than the server's limit of 4000000 pixels");
  httplib::MultipartFormDataItems path_name = Pair();
  path_name[0].filename = "../../etc/passwd";
  const auto res = client_->Post("/api/match", path_name);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(nlohmann::json::parse(res->body)["image0"], "passwd") << "a name, never a path";

  const auto form = client_->Post("/api/match", "method=sift", "application/x-www-form-urlencoded");
  EXPECT_EQ(form->status, 415);
  EXPECT_NE(form->body.find("multipart/form-data"), std::string::npos);
  const auto query = client_->Post("/api/match?method=orb", Pair());
  EXPECT_EQ(query->status, 400);
  const auto get = client_->Get("/api/match");
  EXPECT_EQ(get->status, 405);
  EXPECT_EQ(get->get_header_value("Allow"), "POST");
  const auto nothing = client_->Get("/etc/passwd");
  EXPECT_EQ(nothing->status, 404);
  EXPECT_EQ(nlohmann::json::parse(nothing->body)["error"], "no such page or API route");
  const auto large = client_->Post("/api/match", std::string(3 << 20, 'x'), "image/png");
  ASSERT_TRUE(large);
  EXPECT_EQ(large->status, 413);
  ExpectAlive();
}

TEST_F(ServerTest, SurvivesMalformedAndHostileRequests) {
  Start();
  // A multipart body that does not follow its boundary.
  const auto broken = client_->Post("/api/match", "--nope\r\ngarbage\r\n",
                                    "multipart/form-data; boundary=xyz");
  ASSERT_TRUE(broken);
  EXPECT_EQ(broken->status, 400);
  EXPECT_EQ(broken->get_header_value("Content-Type"), "application/json");
  // Headers over the library's 8 KiB line limit.
  httplib::Headers huge = {{"X-Huge", std::string(64 << 10, 'a')}};
  const auto big_header = client_->Get("/healthz", huge);
  if (big_header) {
    EXPECT_GE(big_header->status, 400);
  }
  ExpectAlive();
  // A client that connects and says nothing is dropped after the read timeout.
  const int sock = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(server_->Port()));
  ::inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr);
  ASSERT_EQ(::connect(sock, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  const std::string partial = "POST /api/match HTTP/1.1\r\nHost: x\r\nContent-Length: 100000\r\n";
  ASSERT_GT(::send(sock, partial.data(), partial.size(), 0), 0);
  const auto start = std::chrono::steady_clock::now();
  timeval tv{5, 0};
  ::setsockopt(sock, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  char buffer[512];
  const ssize_t got = ::recv(sock, buffer, sizeof(buffer), 0);
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ::close(sock);
  // Dropped after the 1 s read timeout: closed, or answered with a 4xx.
  const std::string answer(buffer, got > 0 ? got : 0);
  if (got > 0) {
    EXPECT_NE(answer.find("HTTP/1.1 4"), std::string::npos) << answer;
  }
  EXPECT_LT(waited, 4.0);
  ExpectAlive();
}

TEST_F(ServerTest, AnswersBusyWithRetryAfterAndKeepsServing) {
  Start(/*real=*/false, /*workers=*/1, /*queue=*/0);
  control_.Close();
  auto held = std::async(std::launch::async, [this] {
    httplib::Client c("127.0.0.1", server_->Port());
    c.set_read_timeout(30, 0);
    return c.Post("/api/match", Pair());
  });
  while (control_.running < 1) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const auto busy = client_->Post("/api/match", Pair());
  ASSERT_TRUE(busy);
  EXPECT_EQ(busy->status, 503);
  EXPECT_EQ(busy->get_header_value("Retry-After"), "2");
  EXPECT_NE(busy->body.find("the server is busy"), std::string::npos);
  ExpectAlive();  // health and the page are answered while the worker is busy
  EXPECT_EQ(client_->Get("/")->status, 200);
  control_.Open();
  const auto first = held.get();
  ASSERT_TRUE(first);
  EXPECT_EQ(first->status, 200);
  EXPECT_EQ(client_->Post("/api/match", Pair())->status, 200);
}

TEST(HttpServer, RefusesAPortInUseAndMissingExamples) {
  FakeMatcherControl control;
  MatchServiceOptions s;
  s.methods = {MatcherMethod::kSift};
  s.create_matcher = FakeFactory(&control);
  MatchService service(s);
  HttpServerOptions h;
  h.port = 0;
  HttpServer first(service, h);
  h.port = first.Port();
  try {
    HttpServer second(service, h);
    FAIL() << "bound a port in use";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot listen on 127.0.0.1:" + std::to_string(h.port)),
              std::string::npos);
  }
  h.port = 0;
  h.examples = {{"x", "/no/such/a.png", "/no/such/b.png"}};
  EXPECT_THROW(HttpServer(service, h), Error);
}

}  // namespace
}  // namespace rcm
