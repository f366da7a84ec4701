// `rcm serve`'s HTTP layer (cpp-httplib): the page, the JSON API and the
// limits in front of the matching service (rcm/serve/match_service.h).
//
//   GET  /                   the page (src/rcm/serve/web/, built into the binary)
//   GET  /healthz            {"status": "ok", "running": .., "waiting": .., ...}
//   GET  /api/methods        methods offered, request fields, defaults, limits
//   GET  /api/examples       the example pairs the server knows
//   GET  /api/examples/P/I   image I (0 or 1) of example pair P
//   POST /api/match          multipart: files image0, image1; option fields
//
// Every answer of status 400 or more is JSON, {"error": "...", "status": N,
// "request_id": "..."}; every answer carries X-Request-Id, which the log
// line of the request repeats. Nothing a request sends (names, paths,
// options) reaches the file system: the examples are read at start.
#pragma once

#include <memory>
#include <ostream>
#include <string>
#include <vector>

namespace rcm {

class MatchService;

// An example pair the page offers: two image files read once at start.
struct ExamplePair {
  // Shown on the page ("graf 1-3").
  std::string name;
  std::string image0;
  std::string image1;
};

// The opencv-doc pairs (graf1/graf3, box/box_in_scene) that exist on this
// machine, from /usr/share/doc/opencv-doc/examples/data.
std::vector<ExamplePair> DefaultExamplePairs();

struct HttpServerOptions {
  // Address to bind; 127.0.0.1 keeps the server to this machine.
  std::string host = "127.0.0.1";
  // Port; 0 picks a free one (Port() tells which).
  int port = 8080;
  // Largest request body in bytes (both images and the fields); more is
  // answered 413 before it is read.
  long long max_upload_bytes = 32LL << 20;
  // A client that sends or reads nothing for this long is dropped.
  int read_timeout_seconds = 10;
  int write_timeout_seconds = 10;
  // Idle keep-alive connections are closed after this long.
  int keep_alive_seconds = 2;
  // Threads that accept connections and run handlers; 0: the service's
  // workers + queue + 16, so that a full queue still leaves threads to answer
  // 503, /healthz and the page at once.
  int connection_threads = 0;
  // The examples offered (DefaultExamplePairs() in `rcm serve`).
  std::vector<ExamplePair> examples;
  // One line per request (id, method, path, status, seconds); null: none.
  std::ostream* log = nullptr;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

class HttpServer {
 public:
  // Reads the examples (throws rcm::Error naming a missing or unreadable
  // file) and binds host:port (throws when it cannot, e.g. the port is taken).
  HttpServer(MatchService& service, HttpServerOptions options);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // The bound port and the page's address, "http://HOST:PORT/".
  int Port() const;
  std::string Url() const;
  // Serves until Stop() is called (from another thread or a signal thread).
  void Listen();
  void Stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace rcm
