#include "rcm/sfm/image_pairs.h"

#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "rcm/util/check.h"

namespace rcm {

std::pair<int, bool> ImageNumbering::Add(const std::string& name) {
  const auto [at, added] = index_.emplace(name, static_cast<int>(names_.size()));
  if (added) names_.push_back(name);
  return {at->second, added};
}

PairsFile ReadPairsFile(const std::string& path) {
  std::error_code ec;
  RCM_CHECK(std::filesystem::is_regular_file(path, ec), "pairs file ", path, " does not exist");
  std::ifstream in(path);
  RCM_CHECK(in.good(), "cannot read pairs file ", path);
  PairsFile file;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line = line.substr(0, hash);
    std::istringstream fields(line);
    std::string a, b, extra;
    if (!(fields >> a)) continue;  // blank
    const std::string where = "pairs file " + path + " line " + std::to_string(number) + ": ";
    if (!(fields >> b) || fields >> extra) {
      file.errors.push_back(where + "expected two image names");
    } else if (a == b) {
      file.errors.push_back(where + "pairs image '" + a + "' with itself");
    } else {
      file.pairs.push_back({a, b, number});
    }
  }
  RCM_CHECK(!in.bad(), "cannot read pairs file ", path);
  return file;
}

std::vector<ImagePair> SelectImagePairs(const std::vector<std::string>& names,
                                        const std::string& spec) {
  const int n = static_cast<int>(names.size());
  std::vector<ImagePair> pairs;
  if (spec == "exhaustive") {
    for (int i = 0; i < n; ++i) {
      for (int j = i + 1; j < n; ++j) pairs.emplace_back(i, j);
    }
    return pairs;
  }
  const std::string seq = "sequential:";
  if (spec.rfind(seq, 0) == 0) {
    int k = 0;
    std::istringstream in(spec.substr(seq.size()));
    RCM_CHECK(in >> k && in.eof() && k >= 1, "--pairs ", spec,
              ": sequential takes a whole number of neighbours >= 1 (sequential:5)");
    for (int i = 0; i < n; ++i) {
      for (int j = i + 1; j <= std::min(n - 1, i + k); ++j) pairs.emplace_back(i, j);
    }
    return pairs;
  }
  std::error_code ec;
  RCM_CHECK(std::filesystem::is_regular_file(spec, ec), "--pairs ", spec,
            " is neither exhaustive, sequential:K nor an existing pairs file");
  const PairsFile file = ReadPairsFile(spec);
  if (!file.errors.empty()) RCM_THROW(file.errors.front());
  std::map<std::string, int> index;
  for (int i = 0; i < n; ++i) index[names[i]] = i;
  std::set<ImagePair> seen;
  for (const PairLine& p : file.pairs) {
    for (const std::string* name : {&p.name0, &p.name1}) {
      RCM_CHECK(index.count(*name), "pairs file ", spec, " line ", p.line, ": image '", *name,
                "' is not among the images (", n, " readable in the folder)");
    }
    const int a = index[p.name0], b = index[p.name1];
    const ImagePair pair(std::min(a, b), std::max(a, b));
    if (seen.insert(pair).second) pairs.push_back(pair);
  }
  RCM_CHECK(!pairs.empty(), "pairs file ", spec, " names no pairs");
  return pairs;
}

}  // namespace rcm
