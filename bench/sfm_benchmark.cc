// rcm_sfm_benchmark: pairs per second of the image-set matcher that rcm sfm
// uses, per-image work cached (reuse) against every pair from scratch, on an
// exhaustive set of images (default: the 10 images of entry-P10).
//   rcm_sfm_benchmark --images DIR [--method rcm-lite --weights W] [--resize 640] [--max-images 10]
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <iostream>

#include "rcm/io/photo_folder.h"
#include "rcm/matching/image_set_matcher.h"
#include "rcm/sfm/image_pairs.h"

int main(int argc, char** argv) {
  CLI::App app{"Pairs per second of rcm sfm's matching, cached and uncached"};
  std::string images, method = "sift", weights, resize = "none";
  int max_images = 10, threads = 2, resize_px = 0;
  app.add_option("--images", images, "folder of images")->required();
  app.add_option("--method", method, "rcm, rcm-lite, sift, orb, akaze")->capture_default_str();
  app.add_option("--weights", weights, "RCM weights");
  app.add_option("--resize", resize_px, "long side (0: native)")->capture_default_str();
  app.add_option("--max-images", max_images, "first N images")->capture_default_str();
  app.add_option("--threads", threads, "threads")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  try {
    std::vector<std::string> names = rcm::ListPhotoFiles(images), paths;
    if (static_cast<int>(names.size()) > max_images) names.resize(max_images);
    for (const auto& n : names) paths.push_back(images + "/" + n);
    const auto pairs = rcm::SelectImagePairs(names, "exhaustive");
    rcm::ImageSetMatcherOptions o;
    o.matcher.method = rcm::ParseMatcherMethod(method);
    o.matcher.weights = weights;
    o.matcher.resize_long_side = resize_px;
    o.matcher.threads = threads;
    o.cache_images = static_cast<int>(paths.size());
    std::printf("%zu images, %zu pairs, %s, resize %d, %d threads\n", paths.size(), pairs.size(),
                method.c_str(), resize_px, threads);
    for (bool reuse : {false, true}) {
      o.reuse = reuse;
      auto m = rcm::CreateImageSetMatcher(paths, o);
      const auto t0 = std::chrono::steady_clock::now();
      size_t matches = 0;
      for (const auto& [a, b] : pairs) matches += m->Match(a, b).size();
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const long long per_image = reuse ? m->stats().extractions : 2 * pairs.size();
      std::printf("%-9s %7.2f pairs/s  (%.1f s, %zu matches, %lld per-image computations)\n",
                  reuse ? "cached" : "uncached", pairs.size() / s, s, matches, per_image);
    }
  } catch (const std::exception& e) {
    std::cerr << "rcm_sfm_benchmark: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
