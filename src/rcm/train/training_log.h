// What a training run reports: a one-line progress bar on stderr, a CSV log
// (one row per step, validation columns filled on validation steps), and a
// loss-curve picture (SVG) drawn from that CSV. No LibTorch, no OpenCV.
#pragma once

#include <cstdint>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

namespace rcm {

// A CSV table with a fixed header; empty cells are missing values.
struct CsvTable {
  std::vector<std::string> columns;
  std::vector<std::vector<std::string>> rows;

  // Index of `column`, or -1.
  int Column(const std::string& column) const;
};

// Reads a CSV written by CsvLog (comma-separated, no quoting). Throws
// rcm::Error when the file cannot be read or a row has the wrong width.
CsvTable ReadCsv(const std::string& path);

// Appends rows to a CSV file. Opening an existing file with the same header
// keeps its rows up to and including `keep_through_step` (column "step") and
// drops later ones (a resumed run rewrites what it is about to redo); an
// existing file with another header is an error.
class CsvLog {
 public:
  CsvLog(const std::string& path, std::vector<std::string> columns,
         int64_t keep_through_step = -1);
  ~CsvLog();
  CsvLog(const CsvLog&) = delete;
  CsvLog& operator=(const CsvLog&) = delete;

  // Writes one row: values by column name (missing ones left empty; an
  // unknown name is an error). Flushed at once.
  void Append(const std::map<std::string, double>& values);
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::vector<std::string> columns_;
  std::FILE* file_ = nullptr;
};

// The one-line progress bar: "step 120/1000 [####    ] 1.9 pairs/s ETA 7m40s
// loss 1.234 c 1.0 f 0.12 s 0.11 lr 2.0e-04". On a terminal it redraws the
// line in place; otherwise it prints a full line every `every` updates.
class ProgressBar {
 public:
  explicit ProgressBar(int64_t total_steps, int every = 10);
  // `rate` in pairs per second, `eta_seconds` < 0 when unknown.
  void Update(int64_t step, double rate, double eta_seconds,
              const std::vector<std::pair<std::string, double>>& terms);
  // Prints a message on its own line (the bar is redrawn on the next update).
  void Message(const std::string& message);
  // Ends the bar's line.
  void Finish();

 private:
  int64_t total_;
  int every_;
  int64_t updates_ = 0;
  bool tty_;
  bool open_line_ = false;
};

// "1h02m", "7m40s", "12s".
std::string FormatDuration(double seconds);

struct LossCurveOptions {
  // Columns drawn in the top panel (training losses), when present.
  std::vector<std::string> loss_columns = {"loss", "loss_c", "loss_f", "loss_s", "loss_d"};
  // Columns drawn in the bottom panel (validation metrics in [0, 1]), when
  // present and not empty everywhere.
  std::vector<std::string> metric_columns = {"val_precision", "val_switch_acc", "val_hom_acc"};
  // Horizontal dashed lines in the validation panel: (label, value), e.g. a
  // baseline's figure that the run is meant to pass.
  std::vector<std::pair<std::string, double>> reference_lines;
  // Logarithmic y axis for the loss panel.
  bool log_y = true;
  // The loss lines are running means over this many steps (raw values drawn
  // faint behind them); 1 draws the raw values only.
  int smooth = 25;
  // Picture size in px.
  int width = 900;
  int height = 640;
  std::string title = "RCM training";

  void Check() const;
};

// Draws the curves of a CsvLog file (x: column "step") as an SVG: axes,
// ticks, grid, legend. Throws rcm::Error when the CSV has no "step" column
// or cannot be read; writes the SVG atomically (tmp + rename).
void WriteLossCurveSvg(const std::string& csv_path, const std::string& svg_path,
                       const LossCurveOptions& options = {});

}  // namespace rcm
