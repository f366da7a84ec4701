#include "rcm/serve/http_server.h"

#include <httplib.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "rcm/serve/match_service.h"
#include "rcm/serve/web_assets.h"
#include "rcm/util/check.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

constexpr char kRequestIdHeader[] = "X-Request-Id";
constexpr char kJson[] = "application/json";
// Longest option field value: every legal one is a few characters.
constexpr std::size_t kMaxFieldBytes = 256;

std::string ReadFileBytes(const std::string& path) {
  std::error_code ec;
  RCM_CHECK(fs::is_regular_file(path, ec), "example image ", path, " does not exist");
  std::ifstream in(path, std::ios::binary);
  RCM_CHECK(in, "cannot open example image ", path);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  RCM_CHECK(!bytes.str().empty(), "example image ", path, " is empty");
  return bytes.str();
}

std::string ImageContentType(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".png") return "image/png";
  if (ext == ".jpg" || ext == ".jpeg") return "image/jpeg";
  return "application/octet-stream";
}

// An upload's file name as the answer may echo it: its last component,
// printable ASCII without quotes or slashes, at most 100 characters.
std::string SafeName(const std::string& filename, const std::string& fallback) {
  std::string name;
  const auto slash = filename.find_last_of("/\\");
  for (char c : slash == std::string::npos ? filename : filename.substr(slash + 1)) {
    if (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-' ||
        c == ' ') {
      name += c;
    }
    if (name.size() == 100) break;
  }
  return name.empty() ? fallback : name;
}

void SendError(httplib::Response& res, int status, const std::string& message) {
  res.status = status;
  const nlohmann::json body = {{"error", message},
                               {"status", status},
                               {"request_id", res.get_header_value(kRequestIdHeader)}};
  res.set_content(body.dump(), kJson);
}

const char* DefaultMessage(int status) {
  switch (status) {
    case 400:
      return "bad request (malformed request line, headers or body)";
    case 404:
      return "no such page or API route";
    case 405:
      return "method not allowed";
    case 413:
      return "the request is larger than the server's upload limit";
    case 414:
      return "the request's URI is too long";
    case 431:
      return "the request's headers are too large";
    default:
      return "the request failed";
  }
}

}  // namespace

std::vector<ExamplePair> DefaultExamplePairs() {
  const fs::path dir = "/usr/share/doc/opencv-doc/examples/data";
  const std::vector<ExamplePair> all = {
      {"graf 1-3 (viewpoint)", (dir / "graf1.png").string(), (dir / "graf3.png").string()},
      {"box in scene", (dir / "box.png").string(), (dir / "box_in_scene.png").string()}};
  std::vector<ExamplePair> present;
  std::error_code ec;
  for (const ExamplePair& p : all) {
    if (fs::is_regular_file(p.image0, ec) && fs::is_regular_file(p.image1, ec)) {
      present.push_back(p);
    }
  }
  return present;
}

void HttpServerOptions::Check() const {
  RCM_CHECK(!host.empty(), "HttpServerOptions.host is empty");
  RCM_CHECK(port >= 0 && port <= 65535, "HttpServerOptions.port must be in [0, 65535], got ",
            port);
  RCM_CHECK(max_upload_bytes > 0, "HttpServerOptions.max_upload_bytes must be > 0");
  RCM_CHECK(read_timeout_seconds > 0 && write_timeout_seconds > 0 && keep_alive_seconds > 0,
            "HttpServerOptions' timeouts must be > 0 s");
  RCM_CHECK(connection_threads >= 0, "HttpServerOptions.connection_threads must be >= 0");
}

struct HttpServer::Impl {
  struct Example {
    std::string name;
    std::string bytes[2];
    std::string type[2];
    std::string file[2];  // base names only, for the page
  };

  Impl(MatchService& s, HttpServerOptions o) : service(s), options(std::move(o)) {}

  std::string NextRequestId() {
    char id[32];
    std::snprintf(id, sizeof(id), "r%06llu",
                  static_cast<unsigned long long>(next_id.fetch_add(1)));
    return id;
  }

  void Log(const httplib::Request& req, const httplib::Response& res) {
    if (options.log == nullptr) return;
    std::string line = res.get_header_value(kRequestIdHeader);
    if (line.empty()) line = "-";
    line += " " + req.method + " " + (req.path.empty() ? "-" : req.path) + " " +
            std::to_string(res.status);
    if (res.has_header("Server-Timing")) line += " " + res.get_header_value("Server-Timing");
    if (res.status >= 400 && res.get_header_value("Content-Type") == kJson) {
      try {
        line += " error: " + nlohmann::json::parse(res.body).value("error", std::string());
      } catch (const std::exception&) {
      }
    }
    std::lock_guard<std::mutex> lock(log_mutex);
    *options.log << "rcm serve: " << line << std::endl;
  }

  void HandleMatch(const httplib::Request& req, httplib::Response& res) {
    if (!req.is_multipart_form_data()) {
      throw RequestError(415, "POST /api/match takes multipart/form-data (files image0 and "
                              "image1, options as fields), got Content-Type '" +
                                  req.get_header_value("Content-Type") + "'");
    }
    if (!req.params.empty()) {
      throw RequestError(400, "POST /api/match takes its options as form fields, not in the "
                              "URL (got '" + req.params.begin()->first + "')");
    }
    MatchRequest request;
    std::map<std::string, std::string> fields;
    bool have[2] = {false, false};
    for (const auto& [name, part] : req.files) {
      if (name == "image0" || name == "image1") {
        const int i = name == "image0" ? 0 : 1;
        if (have[i]) throw RequestError(400, "file field '" + name + "' is given twice");
        have[i] = true;
        const std::string& type = part.content_type;
        if (!type.empty() && type.rfind("image/", 0) != 0 && type != "application/octet-stream") {
          throw RequestError(415, "file '" + name + "' has Content-Type '" + type +
                                      "'; an image (image/png, image/jpeg, ...) is expected");
        }
        std::vector<std::uint8_t>& bytes = i == 0 ? request.image0 : request.image1;
        bytes.assign(part.content.begin(), part.content.end());
        (i == 0 ? request.name0 : request.name1) = SafeName(part.filename, name);
      } else {
        if (!part.filename.empty()) {
          throw RequestError(400, "unexpected file field '" + SafeName(name, "?") +
                                      "' (the files are image0 and image1)");
        }
        if (fields.count(name) != 0) {
          throw RequestError(400, "field '" + SafeName(name, "?") + "' is given twice");
        }
        if (part.content.size() > kMaxFieldBytes) {
          throw RequestError(400, "field '" + SafeName(name, "?") + "' is longer than " +
                                      std::to_string(kMaxFieldBytes) + " bytes");
        }
        fields[name] = part.content;
      }
    }
    for (int i = 0; i < 2; ++i) {
      if (!have[i]) {
        throw RequestError(400, "missing file field 'image" + std::to_string(i) +
                                    "' (POST two images as image0 and image1)");
      }
    }
    try {
      ParseMatchFields(fields, service.options(), &request);
    } catch (const RequestError&) {
      throw;
    } catch (const std::exception& e) {
      throw RequestError(400, ClientMessage(e));
    }
    const nlohmann::json answer = service.Match(request, res.get_header_value(kRequestIdHeader));
    char timing[64];
    std::snprintf(timing, sizeof(timing), "total;dur=%.1f",
                  1000.0 * answer["timings"]["total_s"].get<double>());
    res.set_header("Server-Timing", timing);
    res.set_content(answer.dump(), kJson);
  }

  void Routes() {
    for (const WebAsset& asset : WebAssets()) {
      const std::string body(reinterpret_cast<const char*>(asset.data), asset.size);
      const std::string type = asset.content_type;
      auto handler = [body, type](const httplib::Request&, httplib::Response& res) {
        // Nothing but this server: scripts, styles, images and connections.
        res.set_header("Content-Security-Policy",
                       "default-src 'self'; img-src 'self' blob: data:; object-src 'none'; "
                       "frame-ancestors 'none'");
        res.set_content(body, type.c_str());
      };
      server.Get(asset.path, handler);
      if (std::string(asset.path) == "/index.html") server.Get("/", handler);
    }
    server.Get("/healthz", [this](const httplib::Request&, httplib::Response& res) {
      nlohmann::json body = service.Load();
      body["status"] = "ok";
      res.set_content(body.dump(), kJson);
    });
    server.Get("/api/methods", [this](const httplib::Request&, httplib::Response& res) {
      nlohmann::json body = service.Methods();
      body["max_upload_bytes"] = options.max_upload_bytes;
      res.set_content(body.dump(), kJson);
    });
    server.Get("/api/examples", [this](const httplib::Request&, httplib::Response& res) {
      nlohmann::json list = nlohmann::json::array();
      for (std::size_t i = 0; i < examples.size(); ++i) {
        list.push_back({{"id", i},
                        {"name", examples[i].name},
                        {"images", {examples[i].file[0], examples[i].file[1]}},
                        {"urls",
                         {"/api/examples/" + std::to_string(i) + "/0",
                          "/api/examples/" + std::to_string(i) + "/1"}}});
      }
      res.set_content(nlohmann::json{{"examples", list}}.dump(), kJson);
    });
    server.Get(R"(/api/examples/(\d{1,4})/([01]))",
               [this](const httplib::Request& req, httplib::Response& res) {
                 const std::size_t pair = std::stoul(req.matches[1].str());
                 const int image = req.matches[2].str() == "1" ? 1 : 0;
                 if (pair >= examples.size()) {
                   return SendError(res, 404, "no example pair " + req.matches[1].str() +
                                                  " (GET /api/examples lists them)");
                 }
                 res.set_content(examples[pair].bytes[image], examples[pair].type[image].c_str());
               });
    server.Post("/api/match", [this](const httplib::Request& req, httplib::Response& res) {
      try {
        HandleMatch(req, res);
      } catch (const RequestError& e) {
        SendError(res, e.status(), e.what());
        if (e.status() == 503) {
          res.set_header("Retry-After",
                         std::to_string(service.options().retry_after_seconds));
        }
      } catch (const std::exception& e) {
        SendError(res, 500, "internal error: " + ClientMessage(e));
      }
    });
    for (const char* path : {"/api/match", "/api/methods", "/api/examples", "/healthz"}) {
      const bool post = std::string(path) == "/api/match";
      auto not_allowed = [post](const httplib::Request& req, httplib::Response& res) {
        res.set_header("Allow", post ? "POST" : "GET");
        SendError(res, 405, req.method + " is not allowed here; use " + (post ? "POST" : "GET"));
      };
      if (post) {
        server.Get(path, not_allowed);
      } else {
        server.Post(path, not_allowed);
      }
      server.Put(path, not_allowed);
      server.Delete(path, not_allowed);
      server.Patch(path, not_allowed);
    }
  }

  MatchService& service;
  HttpServerOptions options;
  httplib::Server server;
  int port = 0;
  std::atomic<unsigned long long> next_id{1};
  std::atomic<bool> listening{false};
  std::atomic<bool> stop_requested{false};
  std::vector<Example> examples;
  std::mutex log_mutex;
};

HttpServer::HttpServer(MatchService& service, HttpServerOptions options)
    : impl_(std::make_unique<Impl>(service, std::move(options))) {
  Impl& s = *impl_;
  s.options.Check();
  for (const ExamplePair& p : s.options.examples) {
    Impl::Example e;
    e.name = p.name;
    const std::string files[2] = {p.image0, p.image1};
    for (int i = 0; i < 2; ++i) {
      e.bytes[i] = ReadFileBytes(files[i]);
      e.type[i] = ImageContentType(files[i]);
      e.file[i] = fs::path(files[i]).filename().string();
    }
    s.examples.push_back(std::move(e));
  }

  const int threads = s.options.connection_threads > 0
                          ? s.options.connection_threads
                          : service.options().workers + service.options().queue + 16;
  s.server.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  // SO_REUSEADDR only: the library's default adds SO_REUSEPORT, with which a
  // second server on a port in use binds too and the kernel splits the
  // connections between the two.
  s.server.set_socket_options([](socket_t sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  s.server.set_payload_max_length(static_cast<std::size_t>(s.options.max_upload_bytes));
  s.server.set_read_timeout(s.options.read_timeout_seconds, 0);
  s.server.set_write_timeout(s.options.write_timeout_seconds, 0);
  s.server.set_keep_alive_timeout(s.options.keep_alive_seconds);
  s.server.set_default_headers({{"X-Content-Type-Options", "nosniff"},
                                {"Cache-Control", "no-store"}});
  s.server.set_pre_routing_handler([&s](const httplib::Request&, httplib::Response& res) {
    res.set_header(kRequestIdHeader, s.NextRequestId());
    return httplib::Server::HandlerResponse::Unhandled;
  });
  // Errors the library answers itself (404, 413, malformed requests) get a
  // JSON body too; the handlers' own JSON errors are left as they are.
  s.server.set_error_handler(httplib::Server::HandlerWithResponse(
      [&s](const httplib::Request&, httplib::Response& res) {
        if (!res.has_header(kRequestIdHeader)) {
          res.set_header(kRequestIdHeader, s.NextRequestId());
        }
        if (!res.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
        SendError(res, res.status, DefaultMessage(res.status));
        return httplib::Server::HandlerResponse::Handled;
      }));
  s.server.set_exception_handler(
      [](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
        std::string message = "internal error";
        try {
          if (ep) std::rethrow_exception(ep);
        } catch (const std::exception& e) {
          message += ": " + ClientMessage(e);
        } catch (...) {
        }
        SendError(res, 500, message);
      });
  s.server.set_logger(
      [&s](const httplib::Request& req, const httplib::Response& res) { s.Log(req, res); });
  s.Routes();

  if (s.options.port == 0) {
    s.port = s.server.bind_to_any_port(s.options.host);
  } else {
    s.port = s.server.bind_to_port(s.options.host, s.options.port) ? s.options.port : -1;
  }
  RCM_CHECK(s.port > 0, "cannot listen on ", s.options.host, ":", s.options.port,
            " (the port is in use, or the host is not an address of this machine)");
}

HttpServer::~HttpServer() { Stop(); }

int HttpServer::Port() const { return impl_->port; }

std::string HttpServer::Url() const {
  const std::string& host = impl_->options.host;
  const bool ipv6 = host.find(':') != std::string::npos;
  return "http://" + (ipv6 ? "[" + host + "]" : host) + ":" + std::to_string(impl_->port) + "/";
}

// Stop() may come before, during or after Listen()'s start: whichever of the
// two flags is seen second makes the other side act.
void HttpServer::Listen() {
  impl_->listening = true;
  if (!impl_->stop_requested) impl_->server.listen_after_bind();
  impl_->listening = false;
}

void HttpServer::Stop() {
  if (!impl_) return;
  impl_->stop_requested = true;
  if (!impl_->listening) return;
  for (int i = 0; i < 5000 && impl_->listening && !impl_->server.is_running(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  impl_->server.stop();
}

}  // namespace rcm
