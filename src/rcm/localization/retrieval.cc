#include "rcm/localization/retrieval.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <opencv2/imgproc.hpp>

#include "rcm/util/check.h"

namespace rcm {

std::vector<float> TinyImageDescriptor(const cv::Mat& image) {
  RCM_CHECK(!image.empty(), "tiny image descriptor of an empty image");
  cv::Mat gray = image;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  cv::Mat small;
  cv::resize(gray, small, cv::Size(32, 24), 0, 0, cv::INTER_AREA);
  small.convertTo(small, CV_32F);
  std::vector<float> d(small.begin<float>(), small.end<float>());
  const float mean = std::accumulate(d.begin(), d.end(), 0.f) / d.size();
  double norm = 0;
  for (float& v : d) v -= mean, norm += double(v) * v;
  norm = std::sqrt(norm);
  if (norm > 0) {
    for (float& v : d) v = static_cast<float>(v / norm);
  }
  return d;
}

std::vector<int> RetrieveNearest(const std::vector<float>& query,
                                 const std::vector<std::vector<float>>& database, int k) {
  std::vector<double> score(database.size());
  for (size_t i = 0; i < database.size(); ++i) {
    RCM_CHECK(database[i].size() == query.size(), "retrieval: descriptor ", i, " has ",
              database[i].size(), " values, the query ", query.size());
    double s = 0;
    for (size_t j = 0; j < query.size(); ++j) s += double(query[j]) * database[i][j];
    score[i] = s;
  }
  std::vector<int> order(database.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return score[a] > score[b]; });
  if (k > 0 && k < static_cast<int>(order.size())) order.resize(k);
  return order;
}

}  // namespace rcm
