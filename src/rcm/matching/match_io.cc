#include "rcm/matching/match_io.h"

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "rcm/util/check.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

bool IsJson(const std::string& path) {
  const std::string ext = fs::path(path).extension().string();
  return ext == ".json" || ext == ".JSON";
}

// Shortest decimal form that reads back to the same float.
std::string FormatFloat(float v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

// The double nearest to the shortest decimal of v, so that JSON shows
// "12.5", not "12.500000953674316", and reads back to v.
double JsonFloat(float v) { return std::strtod(FormatFloat(v).c_str(), nullptr); }

void CheckMatches(const Matches& m, const std::string& path) {
  RCM_CHECK(m.points1.size() == m.points0.size() && m.confidence.size() == m.points0.size(),
            "cannot write ", path, ": matches have ", m.points0.size(), " points0, ",
            m.points1.size(), " points1 and ", m.confidence.size(), " confidences");
  const auto finite = [](const Point2f& p) { return std::isfinite(p.x) && std::isfinite(p.y); };
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (!finite(m.points0[i]) || !finite(m.points1[i]) || !std::isfinite(m.confidence[i])) {
      RCM_THROW("cannot write ", path, ": match ", i, " has a non-finite value");
    }
  }
  for (std::size_t i = 0; i < m.source_keypoints.size(); ++i) {
    if (!finite(m.source_keypoints[i])) {
      RCM_THROW("cannot write ", path, ": source keypoint ", i, " has a non-finite value");
    }
  }
}

void WriteText(std::ostream& out, const std::string& path, const Matches& m,
               const MatchFileInfo& info) {
  for (const std::string* s : {&info.method, &info.image0, &info.image1}) {
    if (s->find_first_of("\r\n") != std::string::npos) {
      RCM_THROW("cannot write ", path, ": a header field contains a line break (use .json)");
    }
  }
  out << "# rcm matches\n"
      << "# method: " << info.method << "\n"
      << "# image0: " << info.image0 << "\n"
      << "# image1: " << info.image1 << "\n"
      << "# size0: " << info.size0[0] << " " << info.size0[1] << "\n"
      << "# size1: " << info.size1[0] << " " << info.size1[1] << "\n"
      << "# switched: " << (m.switched ? "true" : "false") << "\n"
      << "# switch_probability: " << FormatFloat(m.switch_probability) << "\n"
      << "# num_matches: " << m.size() << "\n"
      << "# columns: x0 y0 x1 y1 confidence\n";
  for (std::size_t i = 0; i < m.size(); ++i) {
    out << FormatFloat(m.points0[i].x) << ' ' << FormatFloat(m.points0[i].y) << ' '
        << FormatFloat(m.points1[i].x) << ' ' << FormatFloat(m.points1[i].y) << ' '
        << FormatFloat(m.confidence[i]) << '\n';
  }
}

// One match or keypoint per line, fields in the documented order; strings and
// numbers formatted by nlohmann (invalid UTF-8 in a path is replaced).
void WriteJson(std::ostream& out, const Matches& m, const MatchFileInfo& info) {
  const auto str = [](const std::string& v) {
    return json(v).dump(-1, ' ', false, json::error_handler_t::replace);
  };
  const auto num = [](float v) { return json(JsonFloat(v)).dump(); };
  out << "{\n"
      << " \"method\": " << str(info.method) << ",\n"
      << " \"image0\": " << str(info.image0) << ",\n"
      << " \"image1\": " << str(info.image1) << ",\n"
      << " \"size0\": [" << info.size0[0] << ", " << info.size0[1] << "],\n"
      << " \"size1\": [" << info.size1[0] << ", " << info.size1[1] << "],\n"
      << " \"switched\": " << (m.switched ? "true" : "false") << ",\n"
      << " \"switch_probability\": " << num(m.switch_probability) << ",\n"
      << " \"num_matches\": " << m.size() << ",\n"
      << " \"matches\": [";
  for (std::size_t i = 0; i < m.size(); ++i) {
    out << (i == 0 ? "\n  [" : ",\n  [") << num(m.points0[i].x) << ", " << num(m.points0[i].y)
        << ", " << num(m.points1[i].x) << ", " << num(m.points1[i].y) << ", "
        << num(m.confidence[i]) << "]";
  }
  out << (m.empty() ? "],\n" : "\n ],\n")
      << " \"num_source_keypoints\": " << m.source_keypoints.size() << ",\n"
      << " \"source_keypoints\": [";
  for (std::size_t i = 0; i < m.source_keypoints.size(); ++i) {
    const Point2f& p = m.source_keypoints[i];
    out << (i == 0 ? "\n  [" : ",\n  [") << num(p.x) << ", " << num(p.y) << "]";
  }
  out << (m.source_keypoints.empty() ? "]\n" : "\n ]\n") << "}\n";
}

std::ifstream OpenForReading(const std::string& path, const char* what = "match file") {
  std::error_code ec;
  if (!fs::exists(path, ec)) RCM_THROW(what, " ", path, " does not exist");
  if (!fs::is_regular_file(path, ec)) RCM_THROW(what, " ", path, " is not a regular file");
  std::ifstream in(path, std::ios::binary);
  if (!in) RCM_THROW("cannot open ", what, " ", path);
  return in;
}

// Parses whitespace-separated floats; false on anything else.
bool ParseFloats(const std::string& s, std::vector<float>* values) {
  values->clear();
  const char* p = s.data();
  const char* end = p + s.size();
  while (true) {
    while (p < end && (*p == ' ' || *p == '\t')) ++p;
    if (p == end) return true;
    float v = 0.f;
    if (*p == '+') ++p;  // from_chars refuses a leading '+'
    const auto r = std::from_chars(p, end, v);
    if (r.ec != std::errc() || (r.ptr < end && *r.ptr != ' ' && *r.ptr != '\t')) return false;
    values->push_back(v);
    p = r.ptr;
  }
}

bool ParseBool(const std::string& s, bool* v) {
  if (s == "true" || s == "1") return *v = true, true;
  if (s == "false" || s == "0") return *v = false, true;
  return false;
}

MatchFile ReadText(const std::string& path) {
  std::ifstream in = OpenForReading(path);
  MatchFile file;
  Matches& m = file.matches;
  long long declared = -1;
  std::string line;
  std::vector<float> values;
  for (int number = 1; std::getline(in, line); ++number) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const auto bad = [&](const std::string& what) {
      RCM_THROW("match file ", path, " line ", number, ": ", what, ": '", line, "'");
    };
    if (line.empty() || line[0] == '#') {
      const auto colon = line.find(':');
      if (colon == std::string::npos) continue;
      std::string key = line.substr(1, colon - 1);
      key.erase(0, key.find_first_not_of(' '));
      key.erase(key.find_last_not_of(' ') + 1);
      std::string value = line.substr(colon + 1);
      if (!value.empty() && value[0] == ' ') value.erase(0, 1);
      if (key == "method") {
        file.info.method = value;
      } else if (key == "image0") {
        file.info.image0 = value;
      } else if (key == "image1") {
        file.info.image1 = value;
      } else if (key == "size0" || key == "size1") {
        std::istringstream is(value);
        std::array<int, 2> size{};
        if (!(is >> size[0] >> size[1])) bad("expected '" + key + ": width height'");
        (key == "size0" ? file.info.size0 : file.info.size1) = size;
      } else if (key == "switched") {
        if (!ParseBool(value, &m.switched)) bad("expected 'switched: true|false'");
      } else if (key == "switch_probability") {
        if (!ParseFloats(value, &values) || values.size() != 1) bad("expected one number");
        m.switch_probability = values[0];
      } else if (key == "num_matches") {
        char* end = nullptr;
        declared = std::strtoll(value.c_str(), &end, 10);
        if (value.empty() || *end != '\0' || declared < 0) bad("expected a match count");
      }
      continue;
    }
    if (!ParseFloats(line, &values)) bad("expected numbers x0 y0 x1 y1 confidence");
    if (values.empty()) continue;  // blank
    if (values.size() != 5) {
      bad("expected 5 numbers x0 y0 x1 y1 confidence, got " + std::to_string(values.size()));
    }
    m.points0.push_back({values[0], values[1]});
    m.points1.push_back({values[2], values[3]});
    m.confidence.push_back(values[4]);
  }
  if (in.bad()) RCM_THROW("reading match file ", path, " failed");
  if (declared >= 0 && static_cast<std::size_t>(declared) != m.size()) {
    RCM_THROW("match file ", path, " declares num_matches: ", declared, " but has ", m.size(),
              " rows (truncated?)");
  }
  return file;
}

// JSON field access with errors naming the file and key.
const json& Field(const json& j, const char* key, const std::string& path) {
  const auto it = j.find(key);
  if (it == j.end()) RCM_THROW("match file ", path, " has no key \"", key, "\"");
  return *it;
}

std::vector<float> NumberRow(const json& row, std::size_t n, const char* key, std::size_t i,
                             const std::string& path) {
  if (!row.is_array() || row.size() != n) {
    RCM_THROW("match file ", path, ": \"", key, "\"[", i, "] must be an array of ", n,
              " numbers, got ", row.dump());
  }
  std::vector<float> v;
  for (const json& x : row) {
    if (!x.is_number()) {
      RCM_THROW("match file ", path, ": \"", key, "\"[", i, "] must hold numbers, got ",
                row.dump());
    }
    v.push_back(x.get<float>());
  }
  return v;
}

MatchFile ReadJson(const std::string& path) {
  std::ifstream in = OpenForReading(path);
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {
    RCM_THROW("match file ", path, " is not valid JSON: ", e.what());
  }
  if (!j.is_object()) RCM_THROW("match file ", path, " must hold a JSON object");
  MatchFile file;
  Matches& m = file.matches;
  const auto string_field = [&](const char* key, std::string* out) {
    if (!j.contains(key)) return;
    if (!j[key].is_string()) RCM_THROW("match file ", path, ": \"", key, "\" must be a string");
    *out = j[key].get<std::string>();
  };
  string_field("method", &file.info.method);
  string_field("image0", &file.info.image0);
  string_field("image1", &file.info.image1);
  for (const char* key : {"size0", "size1"}) {
    if (!j.contains(key)) continue;
    const json& s = j[key];
    if (!s.is_array() || s.size() != 2 || !s[0].is_number_integer() || !s[1].is_number_integer()) {
      RCM_THROW("match file ", path, ": \"", key, "\" must be [width, height], got ", s.dump());
    }
    (std::string(key) == "size0" ? file.info.size0 : file.info.size1) = {s[0].get<int>(),
                                                                         s[1].get<int>()};
  }
  if (j.contains("switched")) {
    if (!j["switched"].is_boolean())
      RCM_THROW("match file ", path, ": \"switched\" must be a bool");
    m.switched = j["switched"].get<bool>();
  }
  if (j.contains("switch_probability")) {
    if (!j["switch_probability"].is_number()) {
      RCM_THROW("match file ", path, ": \"switch_probability\" must be a number");
    }
    m.switch_probability = j["switch_probability"].get<float>();
  }
  const json& rows = Field(j, "matches", path);
  if (!rows.is_array()) RCM_THROW("match file ", path, ": \"matches\" must be an array");
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const std::vector<float> v = NumberRow(rows[i], 5, "matches", i, path);
    m.points0.push_back({v[0], v[1]});
    m.points1.push_back({v[2], v[3]});
    m.confidence.push_back(v[4]);
  }
  if (j.contains("source_keypoints")) {
    const json& kps = j["source_keypoints"];
    if (!kps.is_array()) RCM_THROW("match file ", path, ": \"source_keypoints\" must be an array");
    for (std::size_t i = 0; i < kps.size(); ++i) {
      const std::vector<float> v = NumberRow(kps[i], 2, "source_keypoints", i, path);
      m.source_keypoints.push_back({v[0], v[1]});
    }
  }
  for (const auto& [key, count] : {std::pair<const char*, std::size_t>{"num_matches", m.size()},
                                   {"num_source_keypoints", m.source_keypoints.size()}}) {
    if (!j.contains(key)) continue;
    if (!j[key].is_number_unsigned() || j[key].get<std::size_t>() != count) {
      RCM_THROW("match file ", path, ": \"", key, "\" is ", j[key].dump(), " but the array has ",
                count, " entries");
    }
  }
  return file;
}

}  // namespace

std::string FormatMatches(const std::string& path, const Matches& matches,
                          const MatchFileInfo& info) {
  RCM_CHECK(!path.empty(), "no path given for the match file");
  CheckMatches(matches, path);
  std::ostringstream out;
  if (IsJson(path)) {
    WriteJson(out, matches, info);
  } else {
    WriteText(out, path, matches, info);
  }
  return out.str();
}

void WriteMatches(const std::string& path, const Matches& matches, const MatchFileInfo& info) {
  WriteFileWhole(path, FormatMatches(path, matches, info));
}

void WriteFileWhole(const std::string& path, const std::string& bytes) {
  RCM_CHECK(!path.empty(), "no path given for the file to write");
  const fs::path dir = fs::path(path).parent_path();
  std::error_code ec;
  if (!dir.empty() && !fs::is_directory(dir, ec)) {
    RCM_THROW("cannot write ", path, ": folder ", dir.string(), " does not exist");
  }
  // Written beside and renamed over `path`: a run cut short never leaves half
  // a file there (rcm sfm --resume and rcm match --pairs --resume keep files).
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) RCM_THROW("cannot open ", tmp, " for writing");
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) {
      fs::remove(tmp, ec);
      RCM_THROW("writing ", path, " failed (disk full?)");
    }
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    RCM_THROW("cannot write ", path, ": renaming the finished file failed");
  }
}

std::string FormatKeypoints(const std::vector<Point2f>& keypoints, const std::string& image) {
  RCM_CHECK(image.find_first_of("\r\n") == std::string::npos,
            "cannot write the keypoints of an image whose name contains a line break");
  std::ostringstream out;
  out << "# rcm keypoints\n# image: " << image << "\n# num_keypoints: " << keypoints.size()
      << "\n# columns: x y\n";
  for (std::size_t i = 0; i < keypoints.size(); ++i) {
    const Point2f& p = keypoints[i];
    RCM_CHECK(std::isfinite(p.x) && std::isfinite(p.y), "cannot write the keypoints of ", image,
              ": keypoint ", i, " has a non-finite value");
    out << FormatFloat(p.x) << ' ' << FormatFloat(p.y) << '\n';
  }
  return out.str();
}

std::vector<Point2f> ReadKeypoints(const std::string& path) {
  std::ifstream in = OpenForReading(path, "keypoint file");
  std::vector<Point2f> keypoints;
  long long declared = -1;
  std::vector<float> values;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.rfind("# num_keypoints: ", 0) == 0) {
      char* end = nullptr;
      declared = std::strtoll(line.c_str() + 17, &end, 10);
      RCM_CHECK(*end == '\0' && declared >= 0, "keypoint file ", path, " line ", number,
                ": expected a keypoint count: '", line, "'");
      continue;
    }
    if (line.empty() || line[0] == '#') continue;
    RCM_CHECK(ParseFloats(line, &values) && values.size() == 2, "keypoint file ", path, " line ",
              number, ": expected 2 numbers x y: '", line, "'");
    keypoints.push_back({values[0], values[1]});
  }
  RCM_CHECK(!in.bad(), "reading keypoint file ", path, " failed");
  RCM_CHECK(declared >= 0, "keypoint file ", path, " has no '# num_keypoints:' line");
  RCM_CHECK(static_cast<std::size_t>(declared) == keypoints.size(), "keypoint file ", path,
            " declares num_keypoints: ", declared, " but has ", keypoints.size(),
            " rows (truncated?)");
  return keypoints;
}

MatchFile ReadMatches(const std::string& path) {
  return IsJson(path) ? ReadJson(path) : ReadText(path);
}

void CheckOutputIsNotInput(const std::string& output, const std::vector<std::string>& inputs,
                           const std::string& what) {
  std::error_code ec;
  const fs::path out = fs::weakly_canonical(output, ec);
  for (const std::string& input : inputs) {
    std::error_code ec_in, ec_eq;
    const fs::path in = fs::weakly_canonical(input, ec_in);
    const bool same_name = !ec && !ec_in && out == in;
    const bool same_file = fs::exists(output, ec_eq) && fs::exists(input, ec_eq) &&
                           fs::equivalent(output, input, ec_eq) && !ec_eq;
    if (same_name || same_file) {
      RCM_THROW("refusing to write ", what, " ", output, ": it is the input image ", input);
    }
  }
}

}  // namespace rcm
