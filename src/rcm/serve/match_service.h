// The matching service behind `rcm serve`, without HTTP: options parsed from
// a request's form fields, matchers loaded once and kept, a fixed number of
// workers with a bounded queue in front, and the JSON answer. The HTTP layer
// (rcm/serve/http_server.h) only moves bytes in and out of it.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "rcm/matching/match_geometry.h"
#include "rcm/matching/matcher.h"
#include "rcm/util/check.h"

namespace rcm {

// An error with the HTTP status it answers with (400 bad option, 413 too
// large, 415 not an image, 503 busy). what() is the bare message, meant for
// the client: no source location.
class RequestError : public Error {
 public:
  RequestError(int status, const std::string& message) : Error(message), status_(status) {}
  int status() const { return status_; }

 private:
  int status_;
};

// The message of an exception as a client should read it: rcm::Error's
// "[file.cc:12] " location and "check failed: cond: " prefixes removed.
std::string ClientMessage(const std::exception& e);

// The robust model fitted to the matches, whose inliers the answer marks
// (GeometryModel, rcm/matching/match_geometry.h): "none", "homography",
// "fundamental"; RequestError(400) on anything else.
GeometryModel ParseGeometryModel(const std::string& name);

struct MatchServiceOptions {
  // The methods offered, loaded at start in this order (with default options).
  std::vector<MatcherMethod> methods = {MatcherMethod::kRcm, MatcherMethod::kSift,
                                        MatcherMethod::kOrb, MatcherMethod::kAkaze};
  // Every matcher's base settings: weights (RCM, for --weights), device,
  // threads. Per-request fields override precision, resize, max_keypoints,
  // max_features, match_threshold, max_fine_std and ratio.
  MatcherOptions matcher;
  // Weights per learned method; a method not named uses DefaultWeightsPath.
  std::map<MatcherMethod, std::string> weights;
  // Requests matched at once, each on one of this many threads of the
  // service's own (the network's workspaces and the allocator's arenas stay
  // with them, whichever connection thread the request came in on).
  int workers = 1;
  // Requests admitted to wait for a worker; one more gets RequestError(503).
  int queue = 8;
  // Matchers kept for option sets other than the defaults (built on first
  // use, least recently used dropped); the defaults are always kept.
  int max_cached_matchers = 8;
  // Most pixels (width x height) of an uploaded image, read from its header
  // before decoding.
  long long max_pixels = 16'000'000;
  // Largest `resize` (long side) a request may ask for: upsampling a small
  // upload to a huge size is as costly as a huge upload.
  int max_resize = 2048;
  // Most `max_keypoints` / `max_features` a request may ask for.
  int max_keypoints = 8192;
  // Seconds a client is told to wait (Retry-After) when the queue is full.
  int retry_after_seconds = 2;
  // Builds a matcher (tests inject slow or failing ones). Empty: CreateMatcher.
  std::function<std::unique_ptr<Matcher>(const MatcherOptions&)> create_matcher;

  // Throws rcm::Error naming the first bad field.
  void Check() const;
};

// One request: the two encoded images and what to do with them.
struct MatchRequest {
  std::vector<std::uint8_t> image0;
  std::vector<std::uint8_t> image1;
  // The uploads' file names, echoed in the answer only (never opened).
  std::string name0 = "image0";
  std::string name1 = "image1";
  MatcherMethod method = MatcherMethod::kRcm;
  // Overrides of the matcher's defaults (unset: the CLI's defaults).
  std::optional<Precision> precision;
  std::optional<int> resize_long_side;  // 0: none
  std::optional<int> max_keypoints;
  std::optional<int> max_features;
  std::optional<float> match_threshold;
  std::optional<float> max_fine_std;
  std::optional<float> ratio;
  // The inlier model and its threshold in pixels (RANSAC, as rcm eval fits it).
  GeometryModel ransac = GeometryModel::kHomography;
  double ransac_threshold = 3.0;
};

// The request fields and what they take (the CLI's flags, '-' as '_').
inline const std::vector<std::string>& MatchRequestFields() {
  static const std::vector<std::string> fields = {
      "method", "precision", "resize", "max_keypoints", "max_features", "match_threshold",
      "max_fine_std", "ratio", "ransac", "ransac_threshold"};
  return fields;
}

// Fills `request`'s options from text fields (name -> value). Throws
// RequestError(400) naming the field on an unknown field, a method the
// service does not offer, or a value out of range.
void ParseMatchFields(const std::map<std::string, std::string>& fields,
                      const MatchServiceOptions& options, MatchRequest* request);

class MatchService {
 public:
  // Loads the default matcher of every method in options.methods (throws
  // rcm::Error when one cannot be loaded, e.g. missing weights) and starts
  // the workers.
  explicit MatchService(MatchServiceOptions options);
  // Finishes the requests admitted, then stops the workers.
  ~MatchService();
  MatchService(const MatchService&) = delete;
  MatchService& operator=(const MatchService&) = delete;

  // Decodes, matches and fits the model on a worker; returns the answer's
  // JSON (docs/serve.md). Waits while the workers are busy. Throws
  // RequestError: 503 when `workers + queue` requests are already in, 413 /
  // 415 / 400 for images too large, not images or refused by the matcher.
  nlohmann::json Match(const MatchRequest& request, const std::string& request_id);

  // GET /api/methods: the methods offered and the request fields' defaults.
  nlohmann::json Methods() const;
  // Requests running and waiting, workers and queue size.
  nlohmann::json Load() const;
  const MatchServiceOptions& options() const { return options_; }

 private:
  struct CachedMatcher {
    std::string key;
    std::shared_ptr<Matcher> matcher;
  };
  MatcherOptions OptionsFor(const MatchRequest& request) const;
  std::shared_ptr<Matcher> GetMatcher(const MatcherOptions& options);
  // The work of Match, on a worker thread; `admitted` is when it was queued.
  nlohmann::json Run(const MatchRequest& request, const std::string& request_id,
                     std::chrono::steady_clock::time_point admitted);
  void WorkerLoop();

  MatchServiceOptions options_;
  // The defaults' matchers, by method: never dropped.
  std::map<std::string, std::shared_ptr<Matcher>> defaults_;
  // Other option sets, most recently used first.
  std::list<CachedMatcher> cache_;
  std::mutex cache_mutex_;
  // Admission and the workers: jobs_ waits for a worker; running_ are on one.
  mutable std::mutex load_mutex_;
  std::condition_variable job_ready_;
  struct Job {
    std::function<nlohmann::json()> work;
    std::promise<nlohmann::json> answer;
  };
  std::deque<Job> jobs_;
  int running_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> workers_;
};

// A matcher's cache key: the fields of `options` that change its output.
std::string MatcherKey(const MatcherOptions& options);

}  // namespace rcm
