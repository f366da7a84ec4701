#include "rcm/localization/retrieval.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "rcm/io/image.h"
#include "rcm/util/check.h"

namespace rcm {

void RetrievalOptions::Check() const {
  RCM_CHECK(descriptor == "vlad" || descriptor == "tiny",
            "retrieval descriptor must be vlad or tiny, got '", descriptor, "'");
  RCM_CHECK(clusters >= 1, "retrieval clusters must be >= 1, got ", clusters);
  RCM_CHECK(max_features >= 1, "retrieval max_features must be >= 1, got ", max_features);
  RCM_CHECK(long_side >= 32, "retrieval long side must be >= 32 px, got ", long_side);
  RCM_CHECK(max_training_features >= clusters, "retrieval max_training_features (",
            max_training_features, ") must be >= clusters (", clusters, ")");
}

namespace {

// Squared distances [rows x centres] by |x|^2 + |c|^2 - 2 x.c.
cv::Mat SquaredDistances(const cv::Mat& x, const cv::Mat& centres) {
  cv::Mat xc;
  cv::gemm(x, centres, -2.0, cv::noArray(), 0.0, xc, cv::GEMM_2_T);
  cv::Mat xx, cc;
  cv::reduce(x.mul(x), xx, 1, cv::REDUCE_SUM);
  cv::reduce(centres.mul(centres), cc, 1, cv::REDUCE_SUM);
  for (int i = 0; i < xc.rows; ++i) {
    float* row = xc.ptr<float>(i);
    for (int k = 0; k < xc.cols; ++k) row[k] += xx.at<float>(i) + cc.at<float>(k);
  }
  return xc;
}

std::vector<int> NearestCentre(const cv::Mat& x, const cv::Mat& centres) {
  const cv::Mat d = SquaredDistances(x, centres);
  std::vector<int> a(x.rows);
  for (int i = 0; i < x.rows; ++i) {
    const float* row = d.ptr<float>(i);
    a[i] = static_cast<int>(std::min_element(row, row + d.cols) - row);
  }
  return a;
}

// k-means++ seeding, then Lloyd's iterations; an emptied centre stays.
cv::Mat KMeans(const cv::Mat& x, int k, std::mt19937_64& rng) {
  cv::Mat centres(k, x.cols, CV_32F);
  std::vector<double> d2(x.rows, std::numeric_limits<double>::infinity());
  int chosen = static_cast<int>(rng() % static_cast<uint64_t>(x.rows));
  for (int c = 0; c < k; ++c) {
    x.row(chosen).copyTo(centres.row(c));
    double total = 0;
    for (int i = 0; i < x.rows; ++i) {
      const double d = cv::norm(x.row(i), centres.row(c), cv::NORM_L2SQR);
      d2[i] = std::min(d2[i], d);
      total += d2[i];
    }
    if (total <= 0) {  // fewer distinct features than centres
      centres = centres.rowRange(0, c + 1).clone();
      break;
    }
    double pick = std::uniform_real_distribution<double>(0, total)(rng);
    chosen = x.rows - 1;
    for (int i = 0; i < x.rows; ++i) {
      pick -= d2[i];
      if (pick < 0) {
        chosen = i;
        break;
      }
    }
  }
  std::vector<int> assigned;
  for (int iteration = 0; iteration < 25; ++iteration) {
    const std::vector<int> a = NearestCentre(x, centres);
    if (a == assigned) break;
    assigned = a;
    cv::Mat sums = cv::Mat::zeros(centres.size(), CV_32F);
    std::vector<int> counts(centres.rows, 0);
    for (int i = 0; i < x.rows; ++i) {
      sums.row(a[i]) += x.row(i);
      ++counts[a[i]];
    }
    for (int c = 0; c < centres.rows; ++c) {
      if (counts[c] > 0) centres.row(c) = sums.row(c) / counts[c];
    }
  }
  return centres;
}

}  // namespace

RetrievalFeatures ComputeRetrievalFeatures(const cv::Mat& image, const RetrievalOptions& options) {
  options.Check();
  RetrievalFeatures f;
  RCM_CHECK(!image.empty(), "retrieval features of an empty image");
  const cv::Mat gray = ToGray(image);
  if (options.descriptor == "tiny") {
    f.tiny = TinyImageDescriptor(gray);
    return f;
  }
  cv::Mat small = gray;
  const int side = std::max(gray.cols, gray.rows);
  if (side > options.long_side) {
    const double s = static_cast<double>(options.long_side) / side;
    cv::resize(gray, small, cv::Size(), s, s, cv::INTER_AREA);
  }
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat d;
  cv::SIFT::create(options.max_features)->detectAndCompute(small, cv::noArray(), keypoints, d);
  if (d.empty()) {
    f.local = cv::Mat(0, 128, CV_32F);
    return f;
  }
  d.convertTo(d, CV_32F);
  // RootSIFT: unit L1 length, then square roots (the Hellinger kernel).
  for (int i = 0; i < d.rows; ++i) {
    cv::Mat row = d.row(i);
    const double l1 = cv::norm(row, cv::NORM_L1);
    if (l1 > 0) row /= l1;
    cv::sqrt(row, row);
  }
  f.local = d;
  return f;
}

ImageRetrieval::ImageRetrieval(const std::vector<RetrievalFeatures>& map,
                               const RetrievalOptions& options)
    : options_(options) {
  options_.Check();
  const bool vlad = options_.descriptor == "vlad";
  for (size_t i = 0; i < map.size(); ++i) {
    RCM_CHECK(vlad ? map[i].tiny.empty() : !map[i].tiny.empty(), "retrieval: map image ", i,
              "'s features are not ", options_.descriptor, " features");
  }
  if (vlad) {
    int rows = 0;
    for (const auto& f : map) rows += f.local.rows;
    std::vector<int> order(rows);
    std::iota(order.begin(), order.end(), 0);
    std::mt19937_64 rng(options_.seed);
    const int n = std::min(rows, options_.max_training_features);
    for (int i = 0; i < n; ++i) {  // the first n of a seeded shuffle
      std::swap(order[i], order[i + static_cast<int>(rng() % static_cast<uint64_t>(rows - i))]);
    }
    std::sort(order.begin(), order.begin() + n);
    cv::Mat all;
    for (const auto& f : map) {
      if (f.local.rows > 0) all.push_back(f.local);
    }
    cv::Mat sample(n, 128, CV_32F);
    for (int i = 0; i < n; ++i) all.row(order[i]).copyTo(sample.row(i));
    if (n > 0) centres_ = KMeans(sample, std::min(options_.clusters, n), rng);
  }
  for (const auto& f : map) database_.push_back(Describe(f));
}

std::vector<float> ImageRetrieval::Describe(const RetrievalFeatures& f) const {
  if (options_.descriptor == "tiny") return f.tiny;
  if (centres_.empty()) return {};
  cv::Mat v = cv::Mat::zeros(centres_.size(), CV_32F);
  if (f.local.rows > 0) {
    const std::vector<int> a = NearestCentre(f.local, centres_);
    for (int i = 0; i < f.local.rows; ++i) v.row(a[i]) += f.local.row(i) - centres_.row(a[i]);
  }
  for (int c = 0; c < v.rows; ++c) {
    cv::Mat row = v.row(c);
    const double n = cv::norm(row);
    if (n > 0) row /= n;
  }
  std::vector<float> d(v.begin<float>(), v.end<float>());
  double norm = 0;
  for (float& x : d) {
    x = std::copysign(std::sqrt(std::abs(x)), x);
    norm += double(x) * x;
  }
  if (norm > 0) {
    for (float& x : d) x = static_cast<float>(x / std::sqrt(norm));
  }
  return d;
}

std::vector<int> ImageRetrieval::Nearest(const RetrievalFeatures& query, int k) const {
  const bool vlad = options_.descriptor == "vlad";
  RCM_CHECK(vlad ? query.tiny.empty() : !query.tiny.empty(),
            "retrieval: the query's features are not ", options_.descriptor, " features");
  return RetrieveNearest(Describe(query), database_, k);
}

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
