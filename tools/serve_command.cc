// `rcm serve`: the matchers behind a web page and a JSON API (docs/serve.md,
// src/rcm/serve/). Loads each method once, binds to localhost unless told
// otherwise, prints its URL, and serves until SIGINT or SIGTERM.
#include <CLI/CLI.hpp>
#include <csignal>
#include <iostream>
#include <memory>
#include <pthread.h>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "rcm/matching/matcher.h"
#include "rcm/serve/http_server.h"
#include "rcm/serve/match_service.h"
#include "rcm/util/check.h"
#include "rcm/util/cpus.h"
#include "tools/commands.h"

namespace rcm {
namespace {

struct ServeCommandOptions {
  std::string host = "127.0.0.1";
  int port = 8080;
  std::string methods = "rcm,sift,orb,akaze";
  std::vector<std::string> weights;  // METHOD=FILE
  int workers = 1;
  int queue = 8;
  double max_upload_mb = 32;
  long long max_pixels = 16'000'000;
  int max_resize = 2048;
  int read_timeout = 10;
  bool no_examples = false;
  bool quiet = false;
  MatcherOptions matcher;
};

std::vector<MatcherMethod> ParseMethods(const std::string& list) {
  std::vector<MatcherMethod> methods;
  std::stringstream in(list);
  std::string name;
  while (std::getline(in, name, ',')) {
    if (!name.empty()) methods.push_back(ParseMatcherMethod(name));
  }
  RCM_CHECK(!methods.empty(), "--methods is empty; give e.g. rcm,sift");
  return methods;
}

void RunServe(const ServeCommandOptions& o) {
  MatchServiceOptions service_options;
  service_options.methods = ParseMethods(o.methods);
  service_options.matcher = o.matcher;
  service_options.matcher.threads = ThreadsOrAllCpus(o.matcher.threads);
  for (const std::string& entry : o.weights) {
    const auto eq = entry.find('=');
    RCM_CHECK(eq != std::string::npos && eq > 0 && eq + 1 < entry.size(),
              "--weights takes METHOD=FILE (e.g. rcm-lite=models/rcm_lite.safetensors), got '",
              entry, "'");
    const MatcherMethod method = ParseMatcherMethod(entry.substr(0, eq));
    RCM_CHECK(TakesWeights(method), "--weights ", entry, ": ", MatcherMethodName(method),
              " takes no weights");
    service_options.weights[method] = entry.substr(eq + 1);
  }
  service_options.workers = o.workers;
  service_options.queue = o.queue;
  service_options.max_pixels = o.max_pixels;
  service_options.max_resize = o.max_resize;
  service_options.Check();

  HttpServerOptions http;
  http.host = o.host;
  http.port = o.port;
  http.max_upload_bytes = static_cast<long long>(o.max_upload_mb * (1 << 20));
  RCM_CHECK(http.max_upload_bytes > 0, "--max-upload-mb must be > 0");
  http.read_timeout_seconds = o.read_timeout;
  http.write_timeout_seconds = o.read_timeout;
  if (!o.no_examples) http.examples = DefaultExamplePairs();
  http.log = o.quiet ? nullptr : &std::cerr;
  http.Check();

  // SIGINT and SIGTERM go to one thread, which stops the server: blocked
  // here, before any thread starts, so that every thread inherits the mask.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  std::cerr << "rcm serve: loading " << o.methods << " ..." << std::endl;
  MatchService service(service_options);
  HttpServer server(service, http);

  std::thread signal_thread([&] {
    int signal = 0;
    sigwait(&stop_signals, &signal);
    server.Stop();
  });
  std::cout << "rcm serve: " << server.Url() << " (methods " << o.methods << "; " << o.workers
            << (o.workers == 1 ? " worker" : " workers") << ", queue " << o.queue
            << "; Ctrl-C stops)" << std::endl;
  server.Listen();
  // Listen returned (a signal, or the socket failed): wake the signal
  // thread if it is still waiting.
  pthread_kill(signal_thread.native_handle(), SIGTERM);
  signal_thread.join();
  std::cout << "rcm serve: stopped" << std::endl;
}

}  // namespace

void AddServeCommand(CLI::App& app) {
  auto o = std::make_shared<ServeCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "serve", "Serve a web page and a JSON API (POST /api/match) that match two images");
  cmd->add_option("--host", o->host,
                  "Address to listen on (127.0.0.1: this machine only; 0.0.0.0: every network)")
      ->capture_default_str();
  cmd->add_option("--port", o->port, "Port (0: any free port; the URL printed says which)")
      ->check(CLI::Range(0, 65535))
      ->capture_default_str();
  cmd->add_option("--methods", o->methods,
                  "Methods offered, loaded at start (comma-separated: rcm, rcm-lite, sift, orb, "
                  "akaze, alike-n, alike-l); the first is the default")
      ->capture_default_str();
  cmd->add_option("--weights", o->weights,
                  "METHOD=FILE weights for a learned method (repeatable); default: the shipped "
                  "models/ and $RCM_SHARED_DIR/pretrained/alike-{n,l}.safetensors");
  cmd->add_option("--workers", o->workers, "Requests matched at once")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--queue", o->queue,
                  "Requests waiting for a worker; beyond them the answer is 503 with Retry-After")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--max-upload-mb", o->max_upload_mb,
                  "Largest request body in MiB (both images); larger is refused with 413")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--max-pixels", o->max_pixels,
                  "Most pixels per image, read from its header before decoding (413 beyond)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--max-resize", o->max_resize, "Largest resize (long side) a request may ask")
      ->check(CLI::Range(32, 16384))
      ->capture_default_str();
  cmd->add_option("--read-timeout", o->read_timeout,
                  "Seconds a client may stay silent (or unread) before it is dropped")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--threads", o->matcher.threads, "CPU threads per match (0: one per CPU)")
      ->capture_default_str();
  cmd->add_option("--device", o->matcher.device, "RCM/ALIKE: cpu, cuda or cuda:N")
      ->capture_default_str();
  cmd->add_flag("--no-examples", o->no_examples,
                "Offer no example pairs (default: opencv-doc's graf and box pairs, when installed)");
  cmd->add_flag("--quiet", o->quiet, "No log line per request");
  cmd->callback([o] { RunServe(*o); });
}

}  // namespace rcm
