#include "rcm/train/training_log.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>

#include "rcm/util/check.h"

namespace rcm {

namespace {

std::vector<std::string> SplitComma(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

std::string FormatValue(double v) {
  if (std::isnan(v)) return "nan";
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.9g", v);
  return buf;
}

}  // namespace

int CsvTable::Column(const std::string& column) const {
  for (size_t i = 0; i < columns.size(); ++i) {
    if (columns[i] == column) return static_cast<int>(i);
  }
  return -1;
}

CsvTable ReadCsv(const std::string& path) {
  std::ifstream in(path);
  RCM_CHECK(in.good(), "cannot read CSV file ", path);
  CsvTable t;
  std::string line;
  RCM_CHECK(static_cast<bool>(std::getline(in, line)), "CSV file ", path, " is empty");
  t.columns = SplitComma(line);
  int64_t number = 1;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    auto row = SplitComma(line);
    RCM_CHECK(row.size() == t.columns.size(), "CSV file ", path, " line ", number, " has ",
              row.size(), " cells, the header ", t.columns.size());
    t.rows.push_back(std::move(row));
  }
  return t;
}

CsvLog::CsvLog(const std::string& path, std::vector<std::string> columns,
               int64_t keep_through_step)
    : path_(path), columns_(std::move(columns)) {
  RCM_CHECK(!columns_.empty(), "a CSV log needs columns");
  std::vector<std::vector<std::string>> kept;
  if (std::filesystem::exists(path_)) {
    const CsvTable old = ReadCsv(path_);
    RCM_CHECK(old.columns == columns_, "CSV log ", path_,
              " has other columns than this run writes; refusing to append");
    const int step_col = old.Column("step");
    for (const auto& row : old.rows) {
      if (step_col >= 0 && std::atoll(row[step_col].c_str()) > keep_through_step) continue;
      kept.push_back(row);
    }
  }
  const std::string tmp = path_ + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    RCM_CHECK(out.good(), "cannot write CSV log ", tmp);
    for (size_t i = 0; i < columns_.size(); ++i) out << (i ? "," : "") << columns_[i];
    out << "\n";
    for (const auto& row : kept) {
      for (size_t i = 0; i < row.size(); ++i) out << (i ? "," : "") << row[i];
      out << "\n";
    }
    RCM_CHECK(out.good(), "cannot write CSV log ", tmp);
  }
  std::filesystem::rename(tmp, path_);
  file_ = std::fopen(path_.c_str(), "a");
  RCM_CHECK(file_ != nullptr, "cannot append to CSV log ", path_);
}

CsvLog::~CsvLog() {
  if (file_ != nullptr) std::fclose(file_);
}

void CsvLog::Append(const std::map<std::string, double>& values) {
  for (const auto& kv : values) {
    RCM_CHECK(std::find(columns_.begin(), columns_.end(), kv.first) != columns_.end(),
              "CSV log ", path_, " has no column ", kv.first);
  }
  std::string line;
  for (size_t i = 0; i < columns_.size(); ++i) {
    if (i) line += ",";
    const auto it = values.find(columns_[i]);
    if (it != values.end()) line += FormatValue(it->second);
  }
  line += "\n";
  RCM_CHECK(std::fputs(line.c_str(), file_) >= 0 && std::fflush(file_) == 0,
            "cannot append to CSV log ", path_);
}

std::string FormatDuration(double seconds) {
  if (!(seconds >= 0) || !std::isfinite(seconds)) return "?";
  const int64_t s = static_cast<int64_t>(std::llround(seconds));
  char buf[32];
  if (s >= 3600) {
    std::snprintf(buf, sizeof(buf), "%lldh%02lldm", static_cast<long long>(s / 3600),
                  static_cast<long long>(s % 3600 / 60));
  } else if (s >= 60) {
    std::snprintf(buf, sizeof(buf), "%lldm%02llds", static_cast<long long>(s / 60),
                  static_cast<long long>(s % 60));
  } else {
    std::snprintf(buf, sizeof(buf), "%llds", static_cast<long long>(s));
  }
  return buf;
}

ProgressBar::ProgressBar(int64_t total_steps, int every)
    : total_(total_steps), every_(std::max(1, every)), tty_(::isatty(2) != 0) {}

void ProgressBar::Update(int64_t step, double rate, double eta_seconds,
                         const std::vector<std::pair<std::string, double>>& terms) {
  ++updates_;
  if (!tty_ && updates_ % every_ != 0 && step != total_) return;
  std::ostringstream line;
  char buf[128];
  line << "step " << step << "/" << total_;
  if (tty_) {
    const int width = 20;
    const int filled =
        total_ > 0 ? static_cast<int>(std::min<int64_t>(width, step * width / total_)) : 0;
    line << " [" << std::string(filled, '#') << std::string(width - filled, ' ') << "]";
  }
  std::snprintf(buf, sizeof(buf), " %.2f pairs/s ETA %s", rate,
                FormatDuration(eta_seconds).c_str());
  line << buf;
  for (const auto& t : terms) {
    if (t.first == "lr") {
      std::snprintf(buf, sizeof(buf), " %s %.1e", t.first.c_str(), t.second);
    } else {
      std::snprintf(buf, sizeof(buf), " %s %.4g", t.first.c_str(), t.second);
    }
    line << buf;
  }
  if (tty_) {
    std::cerr << "\r" << line.str() << "\033[K" << std::flush;
    open_line_ = true;
  } else {
    std::cerr << line.str() << std::endl;
  }
}

void ProgressBar::Message(const std::string& message) {
  if (open_line_) std::cerr << "\r\033[K";
  open_line_ = false;
  std::cerr << message << std::endl;
}

void ProgressBar::Finish() {
  if (open_line_) std::cerr << std::endl;
  open_line_ = false;
}

void LossCurveOptions::Check() const {
  RCM_CHECK(smooth >= 1, "smooth must be >= 1, got ", smooth);
  RCM_CHECK(width >= 200 && height >= 200, "picture too small: ", width, "x", height);
}

namespace {

struct Series {
  std::string name;
  std::vector<double> x, y;
};

const char* kColors[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b"};

// `color` (#rrggbb) mixed with white: share `t` of white. Used instead of
// opacity, which some renderers (ImageMagick's) mishandle.
std::string Lighten(const char* color, double t) {
  const unsigned v = static_cast<unsigned>(std::strtoul(color + 1, nullptr, 16));
  char buf[8];
  auto mix = [t](unsigned c) { return static_cast<unsigned>(std::lround(c + (255 - c) * t)); };
  std::snprintf(buf, sizeof(buf), "#%02x%02x%02x", mix(v >> 16 & 255), mix(v >> 8 & 255),
                mix(v & 255));
  return buf;
}

// Round tick steps: 1, 2, 5 × 10^k, about `target` ticks over [lo, hi].
std::vector<double> LinearTicks(double lo, double hi, int target) {
  std::vector<double> ticks;
  if (!(hi > lo)) return {lo};
  const double raw = (hi - lo) / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * mag >= raw) {
      step = m * mag;
      break;
    }
  }
  for (double t = std::ceil(lo / step) * step; t <= hi + 1e-9 * step; t += step) {
    ticks.push_back(std::abs(t) < 1e-12 * step ? 0.0 : t);
  }
  return ticks;
}

std::string Num(double v) {
  char buf[32];
  if (v != 0 && (std::abs(v) >= 1e5 || std::abs(v) < 1e-3)) {
    std::snprintf(buf, sizeof(buf), "%.0e", v);
  } else {
    std::snprintf(buf, sizeof(buf), "%g", v);
  }
  return buf;
}

std::string Escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else if (c == '&') out += "&amp;";
    else if (c == '\'') out += "&#39;";
    else if (c == '"') out += "&quot;";
    else out += c;
  }
  return out;
}

struct Panel {
  double left, top, width, height;
  double x0, x1, y0, y1;  // data range (y in log10 when log)
  bool log = false;
  double X(double x) const { return left + (x1 > x0 ? (x - x0) / (x1 - x0) : 0.5) * width; }
  double Y(double y) const {
    const double v = log ? std::log10(y) : y;
    return top + height - (y1 > y0 ? (v - y0) / (y1 - y0) : 0.5) * height;
  }
};

void DrawPanel(std::ostream& svg, const Panel& p, const std::vector<Series>& raw,
               const std::vector<Series>& lines, const std::string& ylabel, bool faint_raw,
               bool legend_bottom) {
  svg << "<rect x='" << p.left << "' y='" << p.top << "' width='" << p.width << "' height='"
      << p.height << "' fill='white' stroke='#333'/>\n";
  // x ticks and grid.
  for (double t : LinearTicks(p.x0, p.x1, 8)) {
    const double x = p.X(t);
    svg << "<line x1='" << x << "' y1='" << p.top << "' x2='" << x << "' y2='"
        << p.top + p.height << "' stroke='#e5e5e5'/>\n";
    svg << "<line x1='" << x << "' y1='" << p.top + p.height << "' x2='" << x << "' y2='"
        << p.top + p.height + 5 << "' stroke='#333'/>\n";
    svg << "<text x='" << x << "' y='" << p.top + p.height + 18
        << "' text-anchor='middle'>" << Num(t) << "</text>\n";
  }
  // y ticks and grid.
  std::vector<double> yticks;
  if (p.log) {
    for (int e = static_cast<int>(std::floor(p.y0)); e <= static_cast<int>(std::ceil(p.y1)); ++e) {
      for (double m : {1.0, 2.0, 5.0}) {
        const double v = m * std::pow(10.0, e);
        const double lv = std::log10(v);
        if (lv >= p.y0 - 1e-9 && lv <= p.y1 + 1e-9) yticks.push_back(v);
      }
    }
  } else {
    yticks = LinearTicks(p.y0, p.y1, 6);
  }
  for (double t : yticks) {
    const double y = p.Y(t);
    svg << "<line x1='" << p.left << "' y1='" << y << "' x2='" << p.left + p.width << "' y2='"
        << y << "' stroke='#e5e5e5'/>\n";
    svg << "<line x1='" << p.left - 5 << "' y1='" << y << "' x2='" << p.left << "' y2='" << y
        << "' stroke='#333'/>\n";
    svg << "<text x='" << p.left - 8 << "' y='" << y + 4 << "' text-anchor='end'>" << Num(t)
        << "</text>\n";
  }
  svg << "<text transform='translate(" << p.left - 52 << "," << p.top + p.height / 2
      << ") rotate(-90)' text-anchor='middle'>" << Escape(ylabel) << "</text>\n";
  auto polyline = [&](const Series& s, const std::string& color, double width) {
    if (s.x.empty()) return;
    if (s.x.size() == 1) {
      svg << "<circle cx='" << p.X(s.x[0]) << "' cy='" << p.Y(s.y[0]) << "' r='3' fill='"
          << color << "'/>\n";
      return;
    }
    svg << "<polyline fill='none' stroke='" << color << "' stroke-width='" << width
        << "' points='";
    for (size_t i = 0; i < s.x.size(); ++i) svg << p.X(s.x[i]) << "," << p.Y(s.y[i]) << " ";
    svg << "'/>\n";
    if (s.x.size() <= 30) {
      for (size_t i = 0; i < s.x.size(); ++i) {
        svg << "<circle cx='" << p.X(s.x[i]) << "' cy='" << p.Y(s.y[i]) << "' r='2.5' fill='"
            << color << "'/>\n";
      }
    }
  };
  if (faint_raw) {
    for (size_t i = 0; i < raw.size(); ++i) polyline(raw[i], Lighten(kColors[i % 6], 0.7), 1.0);
  }
  for (size_t i = 0; i < lines.size(); ++i) polyline(lines[i], kColors[i % 6], 2.0);
  // Legend, top or bottom right inside the panel (falling losses leave the
  // top right free, rising metrics the bottom right).
  const double legend_h = 8 + 18 * lines.size();
  const double lx = p.left + p.width - 170,
               ly = legend_bottom ? p.top + p.height - 10 - legend_h : p.top + 10;
  svg << "<rect x='" << lx << "' y='" << ly << "' width='160' height='" << legend_h
      << "' fill='white' fill-opacity='0.85' stroke='#999'/>\n";
  for (size_t i = 0; i < lines.size(); ++i) {
    const double y = ly + 16 + 18 * i;
    svg << "<line x1='" << lx + 8 << "' y1='" << y - 4 << "' x2='" << lx + 32 << "' y2='" << y - 4
        << "' stroke='" << kColors[i % 6] << "' stroke-width='2.5'/>\n";
    svg << "<text x='" << lx + 40 << "' y='" << y << "'>" << Escape(lines[i].name) << "</text>\n";
  }
}

std::vector<Series> CollectSeries(const CsvTable& t, const std::vector<std::string>& names,
                                  bool positive_only) {
  const int sx = t.Column("step");
  std::vector<Series> out;
  for (const auto& name : names) {
    const int c = t.Column(name);
    if (c < 0) continue;
    Series s;
    s.name = name;
    for (const auto& row : t.rows) {
      if (row[c].empty()) continue;
      const double x = std::atof(row[sx].c_str()), y = std::atof(row[c].c_str());
      if (!std::isfinite(y) || (positive_only && y <= 0)) continue;
      s.x.push_back(x);
      s.y.push_back(y);
    }
    if (!s.x.empty()) out.push_back(std::move(s));
  }
  return out;
}

Series RunningMean(const Series& s, int window) {
  Series m;
  m.name = s.name;
  double sum = 0;
  for (size_t i = 0; i < s.y.size(); ++i) {
    sum += s.y[i];
    if (i >= static_cast<size_t>(window)) sum -= s.y[i - window];
    const size_t n = std::min(i + 1, static_cast<size_t>(window));
    m.x.push_back(s.x[i]);
    m.y.push_back(sum / n);
  }
  return m;
}

}  // namespace

void WriteLossCurveSvg(const std::string& csv_path, const std::string& svg_path,
                       const LossCurveOptions& options) {
  options.Check();
  const CsvTable t = ReadCsv(csv_path);
  RCM_CHECK(t.Column("step") >= 0, "CSV file ", csv_path, " has no step column");
  const auto losses = CollectSeries(t, options.loss_columns, options.log_y);
  const auto metrics = CollectSeries(t, options.metric_columns, false);

  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0;
  for (const auto* group : {&losses, &metrics}) {
    for (const auto& s : *group) {
      x0 = std::min(x0, s.x.front());
      x1 = std::max(x1, s.x.back());
    }
  }
  if (!std::isfinite(x0)) x0 = 0, x1 = 1;
  if (x1 <= x0) x1 = x0 + 1;

  const double W = options.width, H = options.height;
  const double left = 80, right = 20, top = 40, gap = 50, bottom = 50;
  const bool two = !metrics.empty();
  const double avail = H - top - bottom - (two ? gap : 0);
  const double h_top = two ? avail * 0.62 : avail, h_bottom = avail - h_top;

  std::ostringstream svg;
  svg << "<svg xmlns='http://www.w3.org/2000/svg' width='" << W << "' height='" << H
      << "' viewBox='0 0 " << W << " " << H
      << "' font-family='DejaVu Sans, Arial, sans-serif' font-size='12'>\n";
  svg << "<rect width='100%' height='100%' fill='#fafafa'/>\n";
  svg << "<text x='" << W / 2 << "' y='24' text-anchor='middle' font-size='16'>"
      << Escape(options.title) << "</text>\n";

  Panel p{left, top, W - left - right, h_top, x0, x1, 0, 1, options.log_y};
  std::vector<Series> smooth;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const auto& s : losses) {
    smooth.push_back(options.smooth > 1 ? RunningMean(s, options.smooth) : s);
    for (double v : s.y) lo = std::min(lo, v), hi = std::max(hi, v);
  }
  if (!std::isfinite(lo)) lo = 0.1, hi = 1;
  if (options.log_y) {
    p.y0 = std::floor(std::log10(lo) * 4) / 4;  // quarter decades
    p.y1 = std::ceil(std::log10(hi) * 4) / 4;
    if (p.y1 <= p.y0) p.y1 = p.y0 + 0.25;
  } else {
    const double pad = 0.05 * std::max(hi - lo, 1e-6);
    p.y0 = std::min(0.0, lo - pad);
    p.y1 = hi + pad;
  }
  DrawPanel(svg, p, losses, smooth,
            options.smooth > 1 ? "training loss (running mean " + std::to_string(options.smooth) +
                                     ")"
                               : "training loss",
            options.smooth > 1, /*legend_bottom=*/false);
  if (!two) {
    svg << "<text x='" << left + p.width / 2 << "' y='" << H - 12
        << "' text-anchor='middle'>step</text>\n";
  } else {
    Panel q{left, top + h_top + gap, W - left - right, h_bottom, x0, x1, 0, 1, false};
    double mhi = 1;
    for (const auto& s : metrics) {
      for (double v : s.y) mhi = std::max(mhi, v);
    }
    q.y1 = mhi * 1.05;
    q.y0 = 0;
    DrawPanel(svg, q, {}, metrics, "validation", false, /*legend_bottom=*/true);
    for (size_t i = 0; i < options.reference_lines.size(); ++i) {
      const auto& [label, value] = options.reference_lines[i];
      if (!std::isfinite(value) || value < q.y0 || value > q.y1) continue;
      const double y = q.Y(value);
      svg << "<line x1='" << q.left << "' y1='" << y << "' x2='" << q.left + q.width << "' y2='"
          << y << "' stroke='#777' stroke-dasharray='6,4'/>\n";
      svg << "<text x='" << q.left + 6 << "' y='" << y - 3 << "' fill='#555' font-size='10'>"
          << Escape(label) << "</text>\n";
    }
    svg << "<text x='" << left + q.width / 2 << "' y='" << H - 12
        << "' text-anchor='middle'>step</text>\n";
  }
  svg << "</svg>\n";

  const std::string tmp = svg_path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    RCM_CHECK(out.good(), "cannot write ", tmp);
    // Attributes are written with ' above; some renderers (ImageMagick's own)
    // only honour "-quoted ones, and text never holds a raw quote (escaped).
    std::string text = svg.str();
    std::replace(text.begin(), text.end(), '\'', '"');
    out << text;
    RCM_CHECK(out.good(), "cannot write ", tmp);
  }
  std::filesystem::rename(tmp, svg_path);
}

}  // namespace rcm
