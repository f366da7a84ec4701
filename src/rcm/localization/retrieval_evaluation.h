// `rcm eval retrieval CAMERAS --images DIR`: how well the retrieval of
// rcm localize (retrieval.h) finds the map images a query should be matched
// with, on a scene whose cameras are known. Each photo in turn is the query
// and the others the map (its vocabulary from them alone); the views it
// should find are its `neighbours` nearest by the angle between the optical
// axes, a proxy for the views that see what it sees in an object or facade
// capture; the recall at K is the share of them among its K retrieved,
// averaged over the queries.
#pragma once

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "rcm/localization/retrieval.h"

namespace rcm {

struct RetrievalEvaluationOptions {
  RetrievalOptions retrieval;
  // The pose neighbours each query should find (>= 1, fewer than the other photos).
  int neighbours = 5;
  // The K to report (each >= 1).
  std::vector<int> ks = {1, 3, 5, 10, 20};

  void Check() const;
};

struct RetrievalEvaluation {
  std::string descriptor;
  int images = 0;
  int neighbours = 0;
  std::vector<std::pair<int, double>> recall;  // (K, mean recall), K capped at images - 1
  double seconds = 0;
};

// Throws rcm::Error naming the file: a bad cameras file (ReadGroundTruthCameras),
// a photo missing from `images`, fewer photos than neighbours + 1, bad options.
RetrievalEvaluation EvaluateRetrieval(const std::filesystem::path& cameras,
                                      const std::filesystem::path& images,
                                      const RetrievalEvaluationOptions& options = {});

}  // namespace rcm
