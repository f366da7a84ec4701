// Synthetic homography pairs from photos (issue 4 item 1): two random views
// of one photo, each a rotated, perspective-distorted crop at its own scale,
// with a scale change of up to about 6× in both directions (log-uniform, so the
// larger-scale image is image 0 or image 1 equally often and the switcher has
// something to learn), photometric changes applied to each image on its own,
// and the exact homography between them.
//
// Pixel convention (spec): pixel centres at integer coordinates, (0, 0) the
// centre of the top-left pixel; images are sampled with grid_sample(bilinear,
// align_corners = true), which follows the same convention.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include <torch/torch.h>

#include "rcm/train/pair_source.h"
#include "rcm/train/photo_pack.h"

namespace rcm {

// Photometric changes, drawn independently for each image of a pair.
struct PhotometricOptions {
  // Gamma g log-uniform in [1/max_gamma, max_gamma]: I ← I^g.
  double max_gamma = 1.5;
  // Contrast factor uniform in [1 − x, 1 + x], about the image mean.
  double max_contrast = 0.3;
  // Brightness offset uniform in [−x, x] (intensities in [0, 1]).
  double max_brightness = 0.1;
  // Gaussian blur with this probability, sigma uniform in [0.3, max_blur_sigma] px.
  double blur_probability = 0.3;
  double max_blur_sigma = 1.2;
  // Additive Gaussian noise with this probability, std uniform in [0, max_noise_std].
  double noise_probability = 0.5;
  double max_noise_std = 0.03;

  void Check() const;
};

struct HomographyPairOptions {
  // Output size of both images; multiples of 16 so that RCM (stride 8) and
  // RCM-Lite (stride 16) both tile them.
  int width = 320;
  int height = 240;
  // Scale change s (image-1 zoom relative to image 0) log-uniform in
  // [1/max_scale, max_scale]: half the pairs have the larger scale in image 1.
  double max_scale = 6.0;
  // Smallest scale change: |log s| is then uniform in [log min_scale,
  // log max_scale] (direction still random), so every pair changes scale by
  // at least min_scale (validation sets of large scale changes); 1 keeps the
  // log-uniform draw above, draw for draw.
  double min_scale = 1.0;
  // In-plane rotation of each view, uniform in [−x, x] degrees (relative
  // rotation up to 2x).
  double max_rotation_deg = 15.0;
  // Perspective of each view: the projective row (a, b) of the view, scaled
  // to the half-size, with |a|, |b| uniform in [0, x]; the corners move by up
  // to about x of the half-size.
  double max_perspective = 0.15;
  // The centre of the zoomed-in view is offset from the wide view's centre by
  // up to this fraction of the wide view's half-size (each axis).
  double max_translation = 0.25;
  // The zoomed-in view samples the photo at about its native resolution (one
  // photo pixel per output pixel, times a factor log-uniform in
  // [1/native_jitter, native_jitter]) when the photo is large enough to hold
  // the wide view at that scale; otherwise both views shrink together, so the
  // zoomed one upsamples as little as the photo allows.
  double native_jitter = 1.25;
  // Photos whose shorter side is below this are refused (rcm::Error naming
  // the photo) when a pair is generated from them.
  int min_photo_side = 128;
  // Photometric changes on (false: the views are exact resamplings of the
  // photo, for tests).
  bool photometric = true;
  PhotometricOptions photometric_options;

  void Check() const;
};

// What was drawn for one pair, for tests and statistics.
struct HomographyPairInfo {
  int64_t photo = 0;        // index into the pack split
  double scale = 1.0;       // s: content in image 1 appears s× larger than in image 0
  double photo_px_per_output_px[2] = {1.0, 1.0};  // sampling step of each view in the photo
};

struct GeneratedHomographyPair {
  TrainingPair pair;
  HomographyPairInfo info;
};

class HomographyPairSource : public PairSource {
 public:
  // `photos` (typically PhotoPack::Split) must not be empty; the source keeps
  // it alive. Throws rcm::Error on bad options or an empty pack.
  HomographyPairSource(std::shared_ptr<const PhotoPack> photos, HomographyPairOptions options = {});

  int64_t size() const override;
  // Photo `index`, geometry and photometry from `generator`. H_0to1 is
  // float64 [3, 3]; geometry = PairGeometry::FromHomography(H, size, size).
  // Throws rcm::Error naming the photo when it is smaller than min_photo_side.
  TrainingPair Get(int64_t index, at::Generator& generator) const override;
  std::string Describe() const override;

  // Get plus what was drawn.
  GeneratedHomographyPair Generate(int64_t index, at::Generator& generator) const;

  const HomographyPairOptions& options() const { return options_; }

 private:
  std::shared_ptr<const PhotoPack> photos_;
  HomographyPairOptions options_;
};

// Applies PhotometricOptions' random changes to an image [1, H, W] (or [H, W])
// in [0, 1]; the result is clamped to [0, 1]. Deterministic given `generator`.
torch::Tensor ApplyPhotometric(const torch::Tensor& image, const PhotometricOptions& options,
                               at::Generator& generator);

// Samples `image` [H, W] float at the points `map` maps every output pixel to:
// map is an [3, 3] homography from output pixels (x, y, 1) to image pixels,
// output [1, height, width]. Bilinear, pixel centres at integers, border
// padding. When the map shrinks (more than ~2 image pixels per output pixel),
// the image is first box-filtered by an integer factor to avoid aliasing.
torch::Tensor WarpImage(const torch::Tensor& image, const torch::Tensor& map, int64_t height,
                        int64_t width);

}  // namespace rcm
