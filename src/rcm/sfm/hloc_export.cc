#include "rcm/sfm/hloc_export.h"

#include <filesystem>
#include <map>
#include <set>
#include <vector>

#include "rcm/matching/match_io.h"
#include "rcm/sfm/image_pairs.h"
#include "rcm/sfm/pair_matching.h"
#include "rcm/util/check.h"

#if RCM_WITH_HDF5
#include <hdf5.h>
#endif

namespace rcm {
namespace {

namespace fs = std::filesystem;

#if RCM_WITH_HDF5
// An HDF5 id closed by its own close function when it goes out of scope.
class H5Id {
 public:
  H5Id(hid_t id, herr_t (*close)(hid_t), const std::string& what) : id_(id), close_(close) {
    RCM_CHECK(id_ >= 0, "HDF5: cannot ", what);
  }
  ~H5Id() { close_(id_); }
  H5Id(const H5Id&) = delete;
  H5Id& operator=(const H5Id&) = delete;
  operator hid_t() const { return id_; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

// One HDF5 file written as PATH.tmp and renamed over PATH when complete.
class H5Writer {
 public:
  explicit H5Writer(const std::string& path)
      : path_(path),
        tmp_(path + ".tmp"),
        file_(H5Fcreate(tmp_.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose,
              "create " + tmp_),
        lcpl_(H5Pcreate(H5P_LINK_CREATE), H5Pclose, "make a link property list") {
    H5Pset_create_intermediate_group(lcpl_, 1);
  }

  // A group at `path` (slashes make nested groups, as h5py does).
  hid_t Group(const std::string& path) {
    auto it = groups_.find(path);
    if (it != groups_.end()) return *it->second;
    auto g = std::make_unique<H5Id>(H5Gcreate2(file_, path.c_str(), lcpl_, H5P_DEFAULT,
                                               H5P_DEFAULT),
                                    H5Gclose, "create group '" + path + "' in " + path_);
    const hid_t id = *g;
    groups_.emplace(path, std::move(g));
    return id;
  }

  void Write(hid_t group, const char* name, hid_t file_type, hid_t memory_type,
             const std::vector<hsize_t>& dims, const void* data) {
    H5Id space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose,
               "make a dataspace");
    H5Id set(H5Dcreate2(group, name, file_type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
             H5Dclose, std::string("create dataset ") + name + " in " + path_);
    bool empty = false;
    for (hsize_t d : dims) empty = empty || d == 0;
    if (!empty) {
      RCM_CHECK(H5Dwrite(set, memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) >= 0,
                "HDF5: cannot write dataset ", name, " to ", path_);
    }
  }

  void Finish() {
    groups_.clear();
    RCM_CHECK(H5Fflush(file_, H5F_SCOPE_GLOBAL) >= 0, "HDF5: cannot flush ", tmp_);
  }
  // After the file is closed (the writer destroyed): the rename.
  static void Commit(const std::string& path) {
    std::error_code ec;
    fs::rename(path + ".tmp", path, ec);
    RCM_CHECK(!ec, "cannot rename ", path, ".tmp to ", path, ": ", ec.message());
  }

 private:
  std::string path_, tmp_;
  H5Id file_;
  H5Id lcpl_;
  std::map<std::string, std::unique_ptr<H5Id>> groups_;
};

// HDF5 prints every failed call's stack to stderr by default; errors here
// become rcm::Error with a message instead.
class QuietHdf5 {
 public:
  QuietHdf5() {
    H5Eget_auto2(H5E_DEFAULT, &func_, &data_);
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
  ~QuietHdf5() { H5Eset_auto2(H5E_DEFAULT, func_, data_); }

 private:
  H5E_auto2_t func_ = nullptr;
  void* data_ = nullptr;
};
#endif

}  // namespace

void HlocExportOptions::Check() const {
  RCM_CHECK(!pairs_file.empty() && !match_dir.empty(), "HlocExportOptions: pairs_file and "
            "match_dir are needed");
  RCM_CHECK(!features_path.empty() && !matches_path.empty() && features_path != matches_path,
            "HlocExportOptions: features_path and matches_path must be two files");
  RCM_CHECK(extension == ".txt" || extension == ".json",
            "HlocExportOptions.extension must be .txt or .json, got '", extension, "'");
  tracks.Check();
}

std::string HlocPairKey(const std::string& name0, const std::string& name1) {
  auto dash = [](std::string s) {
    for (char& c : s) c = c == '/' ? '-' : c;
    return s;
  };
  return dash(name0) + "/" + dash(name1);
}

HlocExportResult ExportHloc(const HlocExportOptions& options) {
  options.Check();
#if !RCM_WITH_HDF5
  RCM_THROW("rcm was built without HDF5 (apt install libhdf5-dev, then rebuild): cannot write ",
            options.features_path);
#else
  const PairsFile file = ReadPairsFile(options.pairs_file);
  HlocExportResult r;
  ImageNumbering images;
  std::vector<std::array<int, 2>> sizes;
  std::vector<PairMatches> pairs;
  std::vector<const PairLine*> lines;
  std::set<std::string> keys;
  for (const PairLine& p : file.pairs) {
    const std::string key = HlocPairKey(p.name0, p.name1);
    if (!keys.insert(key).second) continue;  // a repeated line
    const std::optional<MatchFile> m = ReadCompleteMatchFile(
        (fs::path(options.match_dir) / PairMatchFileName(p.name0, p.name1, options.extension))
            .string());
    if (!m) {
      ++r.missing;
      continue;
    }
    int ij[2];
    for (int k = 0; k < 2; ++k) {
      const std::string& n = k == 0 ? p.name0 : p.name1;
      const auto [i, added] = images.Add(n);
      if (added) sizes.push_back(k == 0 ? m->info.size0 : m->info.size1);
      ij[k] = i;
    }
    pairs.push_back({{ij[0], ij[1]}, m->matches});
    lines.push_back(&p);
  }
  RCM_CHECK(!pairs.empty(), "no pair of ", options.pairs_file, " has a match file in ",
            options.match_dir, " (run rcm match --pairs first)");
  // Semi-dense matches: no per-image detections, keypoints from the points.
  const std::vector<std::string>& names = images.names();
  const TrackGraph graph = BuildTracks(std::vector<std::vector<Point2f>>(names.size()), pairs,
                                       options.tracks);

  QuietHdf5 quiet;
  {
    H5Writer features(options.features_path);
    for (size_t i = 0; i < names.size(); ++i) {
      const hid_t g = features.Group(names[i]);
      const std::vector<Point2f>& k = graph.keypoints[i];
      static_assert(sizeof(Point2f) == 2 * sizeof(float), "Point2f is two packed floats");
      features.Write(g, "keypoints", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {k.size(), 2}, k.data());
      const int64_t size[2] = {sizes[i][0], sizes[i][1]};
      features.Write(g, "image_size", H5T_STD_I64LE, H5T_NATIVE_INT64, {2}, size);
      r.keypoints += static_cast<int64_t>(k.size());
    }
    features.Finish();
  }
  H5Writer::Commit(options.features_path);
  {
    H5Writer matches(options.matches_path);
    for (size_t p = 0; p < pairs.size(); ++p) {
      const auto [a, b] = pairs[p].pair;
      std::vector<int32_t> matches0(graph.keypoints[a].size(), -1);
      std::vector<float> scores0(graph.keypoints[a].size(), 0.f);
      for (size_t k = 0; k < graph.matches[p].size(); ++k) {
        matches0[graph.matches[p][k][0]] = static_cast<int32_t>(graph.matches[p][k][1]);
        scores0[graph.matches[p][k][0]] = graph.confidence[p][k];
      }
      const hid_t g = matches.Group(HlocPairKey(lines[p]->name0, lines[p]->name1));
      matches.Write(g, "matches0", H5T_STD_I32LE, H5T_NATIVE_INT32, {matches0.size()},
                    matches0.data());
      matches.Write(g, "matching_scores0", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {scores0.size()},
                    scores0.data());
    }
    matches.Finish();
  }
  H5Writer::Commit(options.matches_path);
  r.images = static_cast<int>(names.size());
  r.pairs = static_cast<int>(pairs.size());
  r.matches = graph.kept_matches;
  r.raw_matches = graph.raw_matches;
  return r;
#endif
}

}  // namespace rcm
