// Which image pairs an SfM run matches (rcm sfm --pairs): every pair, each
// image with the next K, or a pairs file (hloc's format: one "name0 name1"
// per line, '#' comments).
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

namespace rcm {

// A pair of indices into the image list, first < second.
using ImagePair = std::pair<int, int>;

// One pair line of a pairs file: the two names as written, and its line number
// (from 1).
struct PairLine {
  std::string name0, name1;
  int line = 0;
};

// A pairs file read line by line: its pair lines in order, and one message
// per malformed line ("pairs file F line N: ..."): not two names, or an image
// paired with itself. Blank lines and '#' comments are skipped.
struct PairsFile {
  std::vector<PairLine> pairs;
  std::vector<std::string> errors;
};

// Reads hloc's pairs format (one "name0 name1" per line). A malformed line
// is reported in `errors` and the other lines are still read; only a missing
// or unreadable file throws rcm::Error (naming it).
PairsFile ReadPairsFile(const std::string& path);

// The images a pairs file names, numbered in order of first mention (what
// `rcm match --pairs` matches and hloc's files list).
class ImageNumbering {
 public:
  // The number of `name` and whether it is new (then it is names().size()-1).
  std::pair<int, bool> Add(const std::string& name);
  const std::vector<std::string>& names() const { return names_; }

 private:
  std::vector<std::string> names_;
  std::map<std::string, int> index_;
};

// `spec` is "exhaustive", "sequential:K" (K >= 1) or the path of a pairs file
// naming images of `names` (file names relative to the image folder). Pairs
// are unique, first < second, in the order found. Throws rcm::Error on a bad
// spec, a missing or unreadable file, a malformed line (naming the file and
// line), a name not in `names` (naming it), or a pair of an image with itself.
std::vector<ImagePair> SelectImagePairs(const std::vector<std::string>& names,
                                        const std::string& spec);

}  // namespace rcm
