#include "rcm/serve/match_service.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <optional>
#include <sstream>

#include "rcm/io/image.h"
#include "rcm/matching/match_geometry.h"
#include "rcm/matching/match_io.h"
#include "rcm/model/config.h"
#include "rcm/util/parse.h"

namespace rcm {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

[[noreturn]] void BadField(const std::string& field, const std::string& value,
                           const std::string& expected) {
  throw RequestError(400, "field '" + field + "': " + expected + ", got '" + value + "'");
}

// A whole number in [lo, hi]; nothing else, not even trailing spaces.
int ParseInt(const std::string& field, const std::string& value, int lo, int hi) {
  const std::optional<long long> n = ParseWholeNumber(value);
  if (!n || *n < lo || *n > hi) {
    BadField(field, value,
             "expected a whole number from " + std::to_string(lo) + " to " + std::to_string(hi));
  }
  return static_cast<int>(*n);
}

double ParseNumber(const std::string& field, const std::string& value, double lo, double hi) {
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(value, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != value.size() || !std::isfinite(v) || v < lo || v > hi) {
    std::ostringstream range;
    range << "expected a number from " << lo << " to " << hi;
    BadField(field, value, range.str());
  }
  return v;
}

nlohmann::json MatrixJson(const cv::Matx33d& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) rows.push_back({m(r, 0), m(r, 1), m(r, 2)});
  return rows;
}

// The robust fit of the request's model: {"model", "threshold", "success",
// "matrix", "num_inliers", "inliers" (0/1 per match)}.
nlohmann::json FitModel(const Matches& matches, GeometryModel model, double threshold) {
  nlohmann::json out = {{"model", GeometryModelName(model)}, {"threshold", threshold}};
  if (model == GeometryModel::kNone) return out;
  const MatchModelFit fit = FitMatchModel(matches, model, threshold);
  out["success"] = fit.success;
  out["matrix"] = fit.success ? MatrixJson(fit.matrix) : nlohmann::json(nullptr);
  nlohmann::json mask = nlohmann::json::array();
  for (char c : fit.inliers) mask.push_back(c ? 1 : 0);
  out["num_inliers"] = fit.num_inliers;
  out["inliers"] = std::move(mask);
  return out;
}

// Decodes an upload after checking, from its header alone, that it is an
// image format we parse and not larger than the limit.
cv::Mat DecodeUpload(const std::vector<std::uint8_t>& bytes, bool color, long long max_pixels,
                     const std::string& field) {
  if (bytes.empty()) throw RequestError(400, "file '" + field + "' is empty (0 bytes)");
  const cv::Size size = ImageSizeFromHeader(bytes);
  if (size.width <= 0 || size.height <= 0) {
    throw RequestError(415, "file '" + field +
                                "' is not an image in a format the server reads (PNG, JPEG, "
                                "BMP, PNM, WebP or TIFF), or its header is damaged");
  }
  const long long pixels = static_cast<long long>(size.width) * size.height;
  if (pixels > max_pixels) {
    throw RequestError(413, "file '" + field + "' is " + std::to_string(size.width) + "x" +
                                std::to_string(size.height) + " (" + std::to_string(pixels) +
                                " pixels), more than the server's limit of " +
                                std::to_string(max_pixels) + " pixels");
  }
  try {
    return DecodeImage(bytes, color, max_pixels, "file '" + field + "'");
  } catch (const Error& e) {
    throw RequestError(400, ClientMessage(e));
  }
}

}  // namespace

std::string ClientMessage(const std::exception& e) {
  std::string m = e.what();
  if (dynamic_cast<const RequestError*>(&e) != nullptr) return m;
  if (!m.empty() && m[0] == '[') {
    const auto end = m.find("] ");
    if (end != std::string::npos) m = m.substr(end + 2);
  }
  if (m.rfind("check failed: ", 0) == 0) {
    // "check failed: cond: message" -> "message"
    const auto colon = m.find(": ", 14);
    if (colon != std::string::npos) m = m.substr(colon + 2);
  }
  return m;
}

GeometryModel ParseGeometryModel(const std::string& name) {
  const std::optional<GeometryModel> model = FindGeometryModel(name);
  if (!model) BadField("ransac", name, "expected none, homography or fundamental");
  return *model;
}

void MatchServiceOptions::Check() const {
  RCM_CHECK(!methods.empty(), "MatchServiceOptions.methods is empty: offer at least one method");
  for (std::size_t i = 0; i < methods.size(); ++i) {
    for (std::size_t j = 0; j < i; ++j) {
      RCM_CHECK(methods[i] != methods[j], "method ", MatcherMethodName(methods[i]),
                " is listed twice");
    }
  }
  matcher.Check();
  RCM_CHECK(workers >= 1, "MatchServiceOptions.workers must be >= 1, got ", workers);
  RCM_CHECK(queue >= 0, "MatchServiceOptions.queue must be >= 0, got ", queue);
  RCM_CHECK(max_cached_matchers >= 0, "MatchServiceOptions.max_cached_matchers must be >= 0");
  RCM_CHECK(max_pixels > 0, "MatchServiceOptions.max_pixels must be > 0, got ", max_pixels);
  RCM_CHECK(max_resize >= 32, "MatchServiceOptions.max_resize must be >= 32, got ", max_resize);
  RCM_CHECK(max_keypoints >= 1, "MatchServiceOptions.max_keypoints must be >= 1");
  RCM_CHECK(retry_after_seconds >= 1, "MatchServiceOptions.retry_after_seconds must be >= 1");
}

void ParseMatchFields(const std::map<std::string, std::string>& fields,
                      const MatchServiceOptions& options, MatchRequest* request) {
  const std::vector<std::string>& known = MatchRequestFields();
  for (const auto& [name, value] : fields) {
    if (std::find(known.begin(), known.end(), name) == known.end()) {
      std::string list;
      for (const std::string& k : known) list += (list.empty() ? "" : ", ") + k;
      throw RequestError(400, "unknown field '" + name + "' (the fields are image0, image1, " +
                                  list + ")");
    }
  }
  auto get = [&](const char* name) -> const std::string* {
    auto it = fields.find(name);
    return it == fields.end() ? nullptr : &it->second;
  };
  if (const std::string* v = get("method")) {
    std::optional<MatcherMethod> method;
    try {
      method = ParseMatcherMethod(*v);
    } catch (const Error&) {
    }
    const bool offered = method && std::find(options.methods.begin(), options.methods.end(),
                                             *method) != options.methods.end();
    if (!offered) {
      std::string list;
      for (MatcherMethod m : options.methods) list += (list.empty() ? "" : ", ") + MatcherMethodName(m);
      BadField("method", *v, "this server offers " + list);
    }
    request->method = *method;
  } else {
    request->method = options.methods.front();
  }
  if (const std::string* v = get("precision")) {
    if (*v != "fp32" && *v != "bf16") BadField("precision", *v, "expected fp32 or bf16");
    request->precision = ParsePrecision(*v);
  }
  if (const std::string* v = get("resize")) {
    request->resize_long_side = *v == "none" ? 0 : ParseInt("resize", *v, 32, options.max_resize);
  }
  if (const std::string* v = get("max_keypoints")) {
    request->max_keypoints = ParseInt("max_keypoints", *v, 1, options.max_keypoints);
  }
  if (const std::string* v = get("max_features")) {
    request->max_features = ParseInt("max_features", *v, 1, options.max_keypoints);
  }
  if (const std::string* v = get("match_threshold")) {
    request->match_threshold = static_cast<float>(ParseNumber("match_threshold", *v, 0, 1));
  }
  if (const std::string* v = get("max_fine_std")) {
    request->max_fine_std = static_cast<float>(ParseNumber("max_fine_std", *v, 0, 100));
  }
  if (const std::string* v = get("ratio")) {
    request->ratio = static_cast<float>(ParseNumber("ratio", *v, 0.01, 1));
  }
  if (const std::string* v = get("ransac")) request->ransac = ParseGeometryModel(*v);
  if (const std::string* v = get("ransac_threshold")) {
    request->ransac_threshold = ParseNumber("ransac_threshold", *v, 0.1, 100);
  }
}

std::string MatcherKey(const MatcherOptions& o) {
  std::ostringstream key;
  key << MatcherMethodName(o.method) << '|' << o.weights << '|' << o.device << '|'
      << PrecisionName(o.precision) << '|' << o.resize_long_side << '|' << o.max_keypoints << '|'
      << o.max_features << '|' << o.ratio << '|' << o.keypoint_threshold << '|';
  if (o.match_threshold) key << *o.match_threshold;
  key << '|';
  if (o.max_fine_std) key << *o.max_fine_std;
  return key.str();
}

MatchService::MatchService(MatchServiceOptions options) : options_(std::move(options)) {
  options_.Check();
  if (!options_.create_matcher) options_.create_matcher = CreateMatcher;
  // Weights resolved once: the answer names them, and a file appearing in
  // $RCM_MODELS_DIR later does not change what a method means.
  for (MatcherMethod method : options_.methods) {
    std::string& w = options_.weights[method];
    if (TakesWeights(method) && w.empty()) w = DefaultWeightsPath(method);
  }
  for (MatcherMethod method : options_.methods) {
    MatchRequest defaults;
    defaults.method = method;
    const MatcherOptions o = OptionsFor(defaults);
    defaults_[MatcherKey(o)] = std::shared_ptr<Matcher>(options_.create_matcher(o));
  }
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

MatchService::~MatchService() {
  {
    std::lock_guard<std::mutex> lock(load_mutex_);
    stopping_ = true;
  }
  job_ready_.notify_all();
  for (std::thread& t : workers_) t.join();
}

MatcherOptions MatchService::OptionsFor(const MatchRequest& r) const {
  MatcherOptions o = options_.matcher;
  o.method = r.method;
  auto w = options_.weights.find(r.method);
  o.weights = w != options_.weights.end() ? w->second : "";
  if (r.precision) o.precision = *r.precision;
  if (r.resize_long_side) o.resize_long_side = *r.resize_long_side;
  if (r.max_keypoints) o.max_keypoints = *r.max_keypoints;
  if (r.max_features) o.max_features = *r.max_features;
  if (r.match_threshold) o.match_threshold = r.match_threshold;
  if (r.max_fine_std) o.max_fine_std = r.max_fine_std;
  if (r.ratio) o.ratio = *r.ratio;
  // Options the method does not read are reset, so that they do not make
  // needless matcher variants (SIFT with another RCM threshold is SIFT).
  const MatcherOptions plain;
  if (!IsRcm(o.method)) {
    o.precision = plain.precision;
    o.max_keypoints = plain.max_keypoints;
    o.match_threshold.reset();
    o.max_fine_std.reset();
  } else {
    o.max_features = plain.max_features;
    o.ratio = plain.ratio;
  }
  if (IsAlike(o.method)) o.ratio = plain.ratio;
  return o;
}

std::shared_ptr<Matcher> MatchService::GetMatcher(const MatcherOptions& o) {
  const std::string key = MatcherKey(o);
  if (auto it = defaults_.find(key); it != defaults_.end()) return it->second;
  std::lock_guard<std::mutex> lock(cache_mutex_);
  for (auto it = cache_.begin(); it != cache_.end(); ++it) {
    if (it->key == key) {
      cache_.splice(cache_.begin(), cache_, it);
      return cache_.front().matcher;
    }
  }
  // Built under the lock: two requests for one new variant load it once.
  std::shared_ptr<Matcher> matcher(options_.create_matcher(o));
  if (options_.max_cached_matchers == 0) return matcher;
  cache_.push_front({key, matcher});
  while (static_cast<int>(cache_.size()) > options_.max_cached_matchers) cache_.pop_back();
  return matcher;
}

nlohmann::json MatchService::Match(const MatchRequest& request, const std::string& request_id) {
  const auto admitted = Clock::now();
  if (std::find(options_.methods.begin(), options_.methods.end(), request.method) ==
      options_.methods.end()) {
    throw RequestError(400, "method " + MatcherMethodName(request.method) +
                                " is not offered by this server");
  }
  std::future<nlohmann::json> answer;
  {
    std::lock_guard<std::mutex> lock(load_mutex_);
    const int waiting = static_cast<int>(jobs_.size());
    if (running_ + waiting >= options_.workers + options_.queue) {
      throw RequestError(503, "the server is busy (" + std::to_string(running_) + " running, " +
                                  std::to_string(waiting) + " waiting, queue of " +
                                  std::to_string(options_.queue) + "); try again in " +
                                  std::to_string(options_.retry_after_seconds) + " s");
    }
    // The caller waits for the answer, so the request outlives the job.
    Job job{[this, &request, &request_id, admitted] { return Run(request, request_id, admitted); },
            {}};
    answer = job.answer.get_future();
    jobs_.push_back(std::move(job));
  }
  job_ready_.notify_one();
  return answer.get();  // rethrows the job's RequestError
}

void MatchService::WorkerLoop() {
  for (;;) {
    Job job;
    {
      std::unique_lock<std::mutex> lock(load_mutex_);
      job_ready_.wait(lock, [&] { return stopping_ || !jobs_.empty(); });
      if (jobs_.empty()) return;  // stopping, and nothing left
      job = std::move(jobs_.front());
      jobs_.pop_front();
      ++running_;
    }
    nlohmann::json result;
    std::exception_ptr error;
    try {
      result = job.work();
    } catch (...) {
      error = std::current_exception();
    }
    // The worker is free before its client hears back, so that the client's
    // next request is never refused for the slot it has just left.
    {
      std::lock_guard<std::mutex> lock(load_mutex_);
      --running_;
    }
    if (error) {
      job.answer.set_exception(error);
    } else {
      job.answer.set_value(std::move(result));
    }
  }
}

nlohmann::json MatchService::Run(const MatchRequest& request, const std::string& request_id,
                                 Clock::time_point start) {
  const double queued = Seconds(start);

  const auto decode_start = Clock::now();
  const bool color = IsAlike(request.method);
  const cv::Mat image0 = DecodeUpload(request.image0, color, options_.max_pixels, "image0");
  const cv::Mat image1 = DecodeUpload(request.image1, color, options_.max_pixels, "image1");
  const double decode = Seconds(decode_start);

  const MatcherOptions o = OptionsFor(request);
  try {
    o.Check();
  } catch (const Error& e) {
    throw RequestError(400, ClientMessage(e));
  }
  const auto load_start = Clock::now();
  const std::shared_ptr<Matcher> matcher = GetMatcher(o);
  const double load = Seconds(load_start);

  const auto match_start = Clock::now();
  Matches matches;
  try {
    matches = matcher->Match(image0, image1);
  } catch (const Error& e) {
    // The matcher refuses what it cannot take (an image smaller than its
    // stride, say): the request's fault.
    throw RequestError(400, ClientMessage(e));
  }
  const double match = Seconds(match_start);

  const auto fit_start = Clock::now();
  nlohmann::json geometry = FitModel(matches, request.ransac, request.ransac_threshold);
  const double fit = Seconds(fit_start);

  // The matches as `rcm match --output FILE.json` writes them, then the rest.
  MatchFileInfo info;
  info.method = matcher->Name();
  info.image0 = request.name0;
  info.image1 = request.name1;
  info.size0 = {image0.cols, image0.rows};
  info.size1 = {image1.cols, image1.rows};
  nlohmann::json answer = nlohmann::json::parse(FormatMatches("answer.json", matches, info));
  answer["request_id"] = request_id;
  answer["source_image"] = matches.switched ? 1 : 0;
  answer["ransac"] = std::move(geometry);
  answer["options"] = {{"precision", PrecisionName(o.precision)},
                       {"resize", o.resize_long_side == 0 ? nlohmann::json("none")
                                                          : nlohmann::json(o.resize_long_side)},
                       {"max_keypoints", o.max_keypoints},
                       {"max_features", o.max_features},
                       {"ratio", o.ratio}};
  answer["timings"] = {{"queue_s", queued},  {"decode_s", decode}, {"load_s", load},
                       {"match_s", match},   {"ransac_s", fit},    {"total_s", Seconds(start)}};
  return answer;
}

nlohmann::json MatchService::Methods() const {
  nlohmann::json methods = nlohmann::json::array();
  for (MatcherMethod m : options_.methods) {
    nlohmann::json entry = {{"name", MatcherMethodName(m)}, {"rcm", IsRcm(m)}};
    // The file's name only: the server's folders are not the client's business.
    if (TakesWeights(m)) {
      entry["weights"] = std::filesystem::path(options_.weights.at(m)).filename().string();
    }
    methods.push_back(std::move(entry));
  }
  // The defaults are the option structs' own, so that they cannot drift.
  const MatcherOptions plain;
  const MatchRequest request;
  return {{"methods", methods},
          {"fields", MatchRequestFields()},
          {"defaults",
           {{"method", MatcherMethodName(options_.methods.front())},
            {"precision", PrecisionName(options_.matcher.precision)},
            {"resize", "none"},
            {"max_keypoints", plain.max_keypoints},
            {"max_features", plain.max_features},
            {"match_threshold", nullptr},
            {"max_fine_std", nullptr},
            {"ratio", plain.ratio},
            {"ransac", GeometryModelName(request.ransac)},
            {"ransac_threshold", request.ransac_threshold}}},
          {"limits",
           {{"max_pixels", options_.max_pixels},
            {"max_resize", options_.max_resize},
            {"max_keypoints", options_.max_keypoints}}}};
}

nlohmann::json MatchService::Load() const {
  std::lock_guard<std::mutex> lock(load_mutex_);
  return {{"running", running_},
          {"waiting", static_cast<int>(jobs_.size())},
          {"workers", options_.workers},
          {"queue", options_.queue}};
}

}  // namespace rcm
