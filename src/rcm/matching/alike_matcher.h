// ALIKE (rcm/model/alike.h) behind the Matcher interface: the authors'
// network and keypoint detector on each image, then mutual nearest neighbours
// on the descriptors (`--method alike-n|alike-l`).
//
//   image     8- or 16-bit, 1, 3 (BGR) or 4 channels, converted to RGB in
//             [0, 1] (grey replicated to three channels); with
//             options.resize_long_side > 0 resized so that its long side has
//             that many pixels (area interpolation when shrinking, bilinear
//             when enlarging); the network pads to 32 itself.
//   keypoints DetectAlikeKeypoints with the authors' settings (NMS radius 2,
//             score > 0.2, border 3 px, soft-argmax at temperature 0.1), at
//             most options.max_features per image.
//   matching  i ↔ j when j is i's nearest neighbour by cosine similarity of
//             the descriptors and i is j's; confidence = that cosine
//             similarity, clamped to [0, 1]. Ordered by keypoint of image 0
//             (highest score first). No ratio test, no threshold.
//   output    points in the given images' pixels (pixel centres at integer
//             coordinates, as everywhere in rcm); source_keypoints = image 0's
//             keypoints; switched = false.
//
// Weights (options.weights, or DefaultWeightsPath) must be the variant the
// method names. options.device and options.threads as for RCM. An image with
// no keypoint above the threshold gives zero matches.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "rcm/matching/matcher.h"

namespace rcm {

// Mutual nearest neighbours of unit descriptors desc0 [N0, D] and desc1
// [N1, D] by cosine similarity: pairs (i, j) with their similarity, in
// increasing i. Ties go to the lower index. Empty inputs give no pairs.
struct MutualMatches {
  std::vector<int64_t> index0, index1;
  std::vector<float> similarity;
};
MutualMatches MutualNearestNeighbours(const torch::Tensor& desc0, const torch::Tensor& desc1);

// options.method must be kAlikeN or kAlikeL and options.weights a file of that
// variant. Throws rcm::Error when the weights are missing, corrupt or of the
// other variant, or the device is unavailable.
std::unique_ptr<Matcher> CreateAlikeMatcher(const MatcherOptions& options);

// The same over a set of images, keypoints and descriptors computed once per
// image (rcm/matching/image_set_matcher.h); images read with ReadColorImage.
class ImageSetMatcher;
struct ImageSetMatcherOptions;
std::unique_ptr<ImageSetMatcher> CreateAlikeImageSetMatcher(const std::vector<std::string>& paths,
                                                            const ImageSetMatcherOptions& options);

}  // namespace rcm
