// Matches two images with rcm's shipped RCM model and prints the number of
// matches and the first few, one per line as `rcm match --output` writes them
// (x0 y0 x1 y1 confidence, pixels of the images as given).
//   match_two_images A.png B.png [N]
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>

#include "rcm/io/image.h"
#include "rcm/matching/matcher.h"
#include "rcm/util/cpus.h"

int main(int argc, char** argv) {
  if (argc < 3 || argc > 4) {
    std::fprintf(stderr, "usage: %s IMAGE0 IMAGE1 [N: matches to print, default 5]\n", argv[0]);
    return 2;
  }
  const int shown = argc == 4 ? std::atoi(argv[3]) : 5;
  try {
    rcm::MatcherOptions options;  // RCM with the shipped weights and their defaults
    options.threads = rcm::CpusAvailable();  // as `rcm match` runs (its --threads 0)
    std::unique_ptr<rcm::Matcher> matcher = rcm::CreateMatcher(options);
    const cv::Mat image0 = rcm::ReadGrayImage(argv[1]);
    const cv::Mat image1 = rcm::ReadGrayImage(argv[2]);
    const rcm::Matches matches = matcher->Match(image0, image1);
    std::printf("%zu matches\n", matches.size());
    for (std::size_t i = 0; i < matches.size() && static_cast<int>(i) < shown; ++i) {
      std::printf("%.9g %.9g %.9g %.9g %.9g\n", matches.points0[i].x, matches.points0[i].y,
                  matches.points1[i].x, matches.points1[i].y, matches.confidence[i]);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "match_two_images: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
