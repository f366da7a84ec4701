#include "rcm/sfm/image_pairs.h"

#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "rcm/util/check.h"

namespace rcm {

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
  std::ifstream file(spec);
  RCM_CHECK(file.good(), "cannot read pairs file ", spec);
  std::map<std::string, int> index;
  for (int i = 0; i < n; ++i) index[names[i]] = i;
  std::set<ImagePair> seen;
  std::string line;
  for (int number = 1; std::getline(file, line); ++number) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line = line.substr(0, hash);
    std::istringstream fields(line);
    std::string a, b, extra;
    if (!(fields >> a)) continue;  // blank
    RCM_CHECK(fields >> b && !(fields >> extra), "pairs file ", spec, " line ", number,
              ": expected two image names");
    for (const std::string* name : {&a, &b}) {
      RCM_CHECK(index.count(*name), "pairs file ", spec, " line ", number, ": image '", *name,
                "' is not among the images (", n, " readable in the folder)");
    }
    RCM_CHECK(a != b, "pairs file ", spec, " line ", number, ": pairs image '", a,
              "' with itself");
    ImagePair p(std::min(index[a], index[b]), std::max(index[a], index[b]));
    if (seen.insert(p).second) pairs.push_back(p);
  }
  RCM_CHECK(!pairs.empty(), "pairs file ", spec, " names no pairs");
  return pairs;
}

}  // namespace rcm
