// Classical baselines: SIFT, ORB or AKAZE keypoints with brute-force
// two-nearest-neighbour matching and Lowe's ratio test (Lowe, IJCV 2004,
// Sec. 7.1). This is the protocol behind the reference figures in
// shared/data/README.md ("SIFT 4096 + ratio 0.8"), and the one code path both
// `rcm match` and `rcm eval` use for --method sift|orb|akaze.
#pragma once

#include <memory>
#include <string>
#include <vector>
#include <opencv2/core.hpp>

#include "rcm/matching/matcher.h"
#include "rcm/matching/matches.h"

namespace rcm {

// Matches image0 to image1 with options.method (kSift, kOrb or kAkaze):
//   SIFT:  cv::SIFT::create(options.max_features), L2 distance;
//   ORB:   cv::ORB::create(options.max_features), Hamming distance;
//   AKAZE: cv::AKAZE::create() (MLDB descriptors), Hamming distance.
// Each descriptor of image 0 is matched to its two nearest neighbours in
// image 1 and kept when d1 < options.ratio * d2 (a descriptor with a single
// candidate in image 1 cannot pass the test and is dropped).
//
// Outputs, in pixels of the given images (OpenCV's convention: (0, 0) is the
// centre of the top-left pixel):
//   points0/points1   the kept matches, ordered by keypoint of image 0;
//   confidence        1 - d1 / d2, in [0, 1]; with ratio 0.8 every kept match
//                     has confidence > 0.2;
//   source_keypoints  all keypoints detected in image 0; switched = false.
//
// Images: 8-bit or 16-bit, 1, 3 or 4 channels (converted with ToGray). When
// options.resize_long_side > 0 each image is first resized (area
// interpolation when shrinking, bilinear when enlarging) so that its long side
// has that many pixels, and the points are mapped back. Keypoints are sorted
// before matching, so the result does not depend on OpenCV's thread count.
//
// Throws rcm::Error on an empty image, on options that fail Check(), or on a
// method that is not one of the three. An image without features (or with a
// side under 8 pixels after resizing) gives zero matches.
Matches MatchFeatures(const cv::Mat& image0, const cv::Mat& image1, const MatcherOptions& options);

// The same behind the Matcher interface (what CreateMatcher returns for these
// methods). Throws rcm::Error when options fail Check() or name another method.
std::unique_ptr<Matcher> CreateFeatureMatcher(const MatcherOptions& options);

// The same over a set of images, features detected once per image
// (rcm/matching/image_set_matcher.h).
class ImageSetMatcher;
struct ImageSetMatcherOptions;
std::unique_ptr<ImageSetMatcher> CreateFeatureImageSetMatcher(
    const std::vector<std::string>& paths, const ImageSetMatcherOptions& options);

}  // namespace rcm
