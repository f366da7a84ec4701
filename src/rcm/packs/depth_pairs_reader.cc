#include "rcm/packs/depth_pairs_reader.h"

#include <cctype>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <vector>

#include "rcm/io/image.h"
#include "rcm/io/safetensors.h"
#include "rcm/util/check.h"

namespace rcm {

namespace fs = std::filesystem;

namespace {

torch::Tensor MatToTensor(const cv::Mat& gray) {
  const cv::Mat m = gray.isContinuous() ? gray : gray.clone();
  auto t = torch::empty({m.rows, m.cols}, torch::kUInt8);
  std::memcpy(t.data_ptr<uint8_t>(), m.data, static_cast<size_t>(m.rows) * m.cols);
  return t;
}

std::string Lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace

void DepthIndexOptions::Check() const {
  RCM_CHECK(max_side == 0 || max_side >= 16, "--max-side must be 0 or at least 16, got ", max_side);
}

torch::Tensor ReadDepthMap(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) RCM_THROW("depth map ", path, " does not exist");
  const std::string ext = Lower(fs::path(path).extension().string());
  if (ext == ".safetensors") {
    const SafetensorsFile file = ReadSafetensors(path);
    const auto it = file.tensors.find("depth");
    if (it == file.tensors.end() || it->second.dim() != 2 || !it->second.is_floating_point()) {
      RCM_THROW("depth map ", path, " must hold a 2-d floating tensor named 'depth' (metres)");
    }
    return it->second.to(torch::kFloat).contiguous();
  }
  if (ext != ".png") {
    RCM_THROW("depth map ", path, " must be a 16-bit PNG (millimetres) or a .safetensors file");
  }
  const cv::Mat m = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (m.empty()) RCM_THROW("cannot decode depth map ", path);
  if (m.type() != CV_16UC1) {
    RCM_THROW("depth map ", path, " must be a single-channel 16-bit PNG in millimetres, got ",
              m.channels(), " channel(s) of ", m.elemSize1() * 8, " bits");
  }
  const cv::Mat c = m.isContinuous() ? m : m.clone();
  auto t = torch::empty({c.rows, c.cols}, torch::kInt32);
  auto* out = t.data_ptr<int32_t>();
  for (int y = 0; y < c.rows; ++y) {
    const auto* row = c.ptr<uint16_t>(y);
    for (int x = 0; x < c.cols; ++x) out[y * c.cols + x] = row[x];
  }
  return t.to(torch::kFloat) / 1000.0f;
}

void WriteDepthPng(const std::string& path, const torch::Tensor& depth_m) {
  RCM_CHECK(depth_m.dim() == 2, "depth must be [H, W]");
  const auto mm = (depth_m.to(torch::kDouble) * 1000).round();
  RCM_CHECK(mm.max().item<double>() <= 65535 && mm.min().item<double>() >= 0,
            "depth for ", path, " must be in [0, 65.535] m for a 16-bit PNG in millimetres");
  const auto u = mm.to(torch::kInt32).contiguous();
  cv::Mat m(static_cast<int>(u.size(0)), static_cast<int>(u.size(1)), CV_16UC1);
  const auto* in = u.data_ptr<int32_t>();
  for (int y = 0; y < m.rows; ++y) {
    for (int x = 0; x < m.cols; ++x) m.at<uint16_t>(y, x) = static_cast<uint16_t>(in[y * m.cols + x]);
  }
  bool ok = false;
  try {
    ok = cv::imwrite(path, m);
  } catch (const cv::Exception& e) {
    RCM_THROW("cannot write depth map ", path, ": ", e.what());
  }
  if (!ok) RCM_THROW("cannot write depth map ", path);
}

DepthPairSet ReadDepthPairsIndex(const std::string& index_path, const DepthIndexOptions& options) {
  options.Check();
  std::ifstream in(index_path);
  if (!in) RCM_THROW("cannot open depth pairs index ", index_path);
  const fs::path root =
      options.root.empty() ? fs::absolute(index_path).parent_path() : fs::path(options.root);
  auto resolve = [&](const std::string& p) {
    const fs::path path(p);
    return (path.is_absolute() ? path : root / path).string();
  };
  DepthPairSet set;
  set.source = index_path;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    std::istringstream fields(line);
    std::vector<std::string> f;
    for (std::string s; fields >> s;) f.push_back(s);
    if (f.empty()) continue;
    const std::string where = index_path + ":" + std::to_string(line_no);
    if (f.size() != 38) {
      RCM_THROW(where, ": expected 38 fields (image0 image1 depth0 depth1 K0(9) K1(9) T_0to1(16)), got ",
                f.size());
    }
    std::vector<double> v;
    for (size_t i = 4; i < f.size(); ++i) {
      try {
        size_t used = 0;
        v.push_back(std::stod(f[i], &used));
        if (used != f[i].size()) throw std::invalid_argument(f[i]);
      } catch (const std::exception&) {
        RCM_THROW(where, ": field ", i + 1, " ('", f[i], "') is not a number");
      }
    }
    DepthPairRecord r;
    r.name = f[0] + " " + f[1];
    for (int k = 0; k < 4; ++k) r.files.push_back(resolve(f[k]));
    r.image0 = MatToTensor(ReadGrayImage(resolve(f[0])));
    r.image1 = MatToTensor(ReadGrayImage(resolve(f[1])));
    r.depth0 = ReadDepthMap(resolve(f[2]));
    r.depth1 = ReadDepthMap(resolve(f[3]));
    r.K0 = torch::tensor(std::vector<double>(v.begin(), v.begin() + 9), torch::kDouble).view({3, 3});
    r.K1 = torch::tensor(std::vector<double>(v.begin() + 9, v.begin() + 18), torch::kDouble).view({3, 3});
    r.T_0to1 = torch::tensor(std::vector<double>(v.begin() + 18, v.end()), torch::kDouble).view({4, 4});
    for (int k = 0; k < 2; ++k) {
      const auto& image = k == 0 ? r.image0 : r.image1;
      const auto& depth = k == 0 ? r.depth0 : r.depth1;
      if (depth.sizes() != image.sizes()) {
        RCM_THROW(where, ": depth map ", resolve(f[2 + k]), " is ", depth.size(1), "x",
                  depth.size(0), " but image ", resolve(f[k]), " is ", image.size(1), "x",
                  image.size(0), "; a depth map must have its image's size");
      }
    }
    try {
      r.Check();
    } catch (const Error& e) {
      RCM_THROW(where, ": ", e.what());
    }
    if (options.max_side > 0) {
      for (int k = 0; k < 2; ++k) {
        auto& image = k == 0 ? r.image0 : r.image1;
        auto& depth = k == 0 ? r.depth0 : r.depth1;
        auto& K = k == 0 ? r.K0 : r.K1;
        const ImageSize to = FitSize({image.size(0), image.size(1)}, options.max_side, 1);
        const ResizedView view = ResizeView(image, depth, K, to);
        image = view.image;
        depth = view.depth;
        K = view.K;
      }
    }
    set.pairs.push_back(std::move(r));
  }
  RCM_CHECK(!set.pairs.empty(), "depth pairs index ", index_path, " lists no pair");
  return set;
}

}  // namespace rcm
