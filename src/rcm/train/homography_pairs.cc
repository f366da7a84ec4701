#include "rcm/train/homography_pairs.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

#include "rcm/util/check.h"

namespace rcm {

namespace {

constexpr double kPi = 3.14159265358979323846;

// A fixed number of uniforms drawn at once, so that the generator advances by
// the same amount whichever branches are taken.
class Uniforms {
 public:
  Uniforms(at::Generator& generator, int64_t n)
      : values_(torch::rand({n}, generator, torch::kDouble)), next_(0) {}
  double Next() {
    RCM_CHECK(next_ < values_.size(0), "internal: ran out of random numbers");
    return values_[next_++].item<double>();
  }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Next(); }
  double LogUniform(double max) { return std::exp(Uniform(-std::log(max), std::log(max))); }

 private:
  torch::Tensor values_;
  int64_t next_;
};

using Mat3 = std::array<double, 9>;  // row-major

Mat3 Mul(const Mat3& a, const Mat3& b) {
  Mat3 c{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) c[3 * i + j] += a[3 * i + k] * b[3 * k + j];
  return c;
}

Mat3 Translation(double x, double y) { return {1, 0, x, 0, 1, y, 0, 0, 1}; }
Mat3 ScaleRotation(double f, double theta) {
  const double c = std::cos(theta) * f, s = std::sin(theta) * f;
  return {c, -s, 0, s, c, 0, 0, 0, 1};
}

// Applies m to (x, y).
std::array<double, 2> Apply(const Mat3& m, double x, double y) {
  const double w = m[6] * x + m[7] * y + m[8];
  return {(m[0] * x + m[1] * y + m[2]) / w, (m[3] * x + m[4] * y + m[5]) / w};
}

torch::Tensor ToTensor(const Mat3& m) {
  return torch::tensor(std::vector<double>(m.begin(), m.end()), torch::kDouble).view({3, 3});
}

torch::Tensor GaussianBlur(const torch::Tensor& image, double sigma) {
  const int64_t radius = std::max<int64_t>(1, static_cast<int64_t>(std::ceil(3 * sigma)));
  auto x = torch::arange(-radius, radius + 1, torch::kFloat);
  auto k = torch::exp(-(x * x) / (2 * sigma * sigma));
  k = k / k.sum();
  auto img = image.view({1, 1, image.size(-2), image.size(-1)});
  namespace F = torch::nn::functional;
  img = F::pad(img, F::PadFuncOptions({radius, radius, radius, radius}).mode(torch::kReplicate));
  img = F::conv2d(img, k.view({1, 1, 1, -1}));
  img = F::conv2d(img, k.view({1, 1, -1, 1}));
  return img.view(image.sizes());
}

}  // namespace

void PhotometricOptions::Check() const {
  RCM_CHECK(max_gamma >= 1, "max_gamma must be >= 1, got ", max_gamma);
  RCM_CHECK(max_contrast >= 0 && max_contrast < 1, "max_contrast must be in [0, 1), got ",
            max_contrast);
  RCM_CHECK(max_brightness >= 0 && max_brightness <= 1, "max_brightness must be in [0, 1], got ",
            max_brightness);
  RCM_CHECK(blur_probability >= 0 && blur_probability <= 1,
            "blur_probability must be in [0, 1], got ", blur_probability);
  RCM_CHECK(max_blur_sigma >= 0.3, "max_blur_sigma must be >= 0.3, got ", max_blur_sigma);
  RCM_CHECK(noise_probability >= 0 && noise_probability <= 1,
            "noise_probability must be in [0, 1], got ", noise_probability);
  RCM_CHECK(max_noise_std >= 0, "max_noise_std must be >= 0, got ", max_noise_std);
}

void HomographyPairOptions::Check() const {
  RCM_CHECK(width > 0 && height > 0 && width % 16 == 0 && height % 16 == 0,
            "output size must be positive multiples of 16 (RCM and RCM-Lite strides), got ", width,
            "x", height);
  RCM_CHECK(max_scale >= 1 && max_scale <= 16, "max_scale must be in [1, 16], got ", max_scale);
  RCM_CHECK(min_scale >= 1 && min_scale <= max_scale, "min_scale must be in [1, max_scale = ",
            max_scale, "], got ", min_scale);
  RCM_CHECK(max_rotation_deg >= 0 && max_rotation_deg <= 180,
            "max_rotation_deg must be in [0, 180], got ", max_rotation_deg);
  RCM_CHECK(max_perspective >= 0 && max_perspective <= 0.3,
            "max_perspective must be in [0, 0.3], got ", max_perspective);
  RCM_CHECK(max_translation >= 0 && max_translation <= 1,
            "max_translation must be in [0, 1], got ", max_translation);
  RCM_CHECK(native_jitter >= 1, "native_jitter must be >= 1, got ", native_jitter);
  RCM_CHECK(min_photo_side >= 16, "min_photo_side must be >= 16, got ", min_photo_side);
  photometric_options.Check();
}

torch::Tensor ApplyPhotometric(const torch::Tensor& image, const PhotometricOptions& o,
                               at::Generator& generator) {
  torch::NoGradGuard no_grad;
  Uniforms u(generator, 7);
  const double gamma = u.LogUniform(o.max_gamma);
  const double contrast = u.Uniform(1 - o.max_contrast, 1 + o.max_contrast);
  const double brightness = u.Uniform(-o.max_brightness, o.max_brightness);
  const bool blur = u.Next() < o.blur_probability;
  const double sigma = u.Uniform(0.3, o.max_blur_sigma);
  const bool noise = u.Next() < o.noise_probability;
  const double noise_std = u.Uniform(0, o.max_noise_std);

  auto img = image.to(torch::kFloat).clamp(0, 1).pow(gamma);
  img = (img - img.mean()) * contrast + img.mean() + brightness;
  if (blur) img = GaussianBlur(img, sigma);
  // Always drawn, so the generator advances alike with and without noise.
  const auto n = torch::randn(img.sizes(), generator, torch::kFloat);
  if (noise) img = img + n * noise_std;
  return img.clamp(0, 1);
}

torch::Tensor WarpImage(const torch::Tensor& image, const torch::Tensor& map, int64_t height,
                        int64_t width) {
  torch::NoGradGuard no_grad;
  namespace F = torch::nn::functional;
  RCM_CHECK(image.dim() == 2, "WarpImage: image must be [H, W]");
  RCM_CHECK(map.sizes() == torch::IntArrayRef({3, 3}), "WarpImage: map must be [3, 3]");
  auto img = image.to(torch::kFloat).view({1, 1, image.size(0), image.size(1)});
  const auto m = map.to(torch::kDouble);

  // Output pixel grid → image pixels.
  const auto ys = torch::arange(height, torch::kDouble), xs = torch::arange(width, torch::kDouble);
  const auto grid = torch::meshgrid({ys, xs}, "ij");
  const auto pts = torch::stack({grid[1].flatten(), grid[0].flatten(),
                                 torch::ones({height * width}, torch::kDouble)},
                                0);  // [3, HW]
  const auto q = torch::matmul(m, pts);
  auto px = q[0] / q[2], py = q[1] / q[2];

  // Sampling step: how many image pixels one output pixel spans (geometric
  // mean of the Jacobian's singular values, at the output centre).
  const double cx = (width - 1) / 2.0, cy = (height - 1) / 2.0;
  auto at = [&](double x, double y) {
    const auto v = torch::matmul(m, torch::tensor({x, y, 1.0}, torch::kDouble));
    return std::array<double, 2>{(v[0] / v[2]).item<double>(), (v[1] / v[2]).item<double>()};
  };
  const auto c = at(cx, cy), dx = at(cx + 1, cy), dy = at(cx, cy + 1);
  const double det = std::abs((dx[0] - c[0]) * (dy[1] - c[1]) - (dx[1] - c[1]) * (dy[0] - c[0]));
  const int64_t factor = std::max<int64_t>(1, static_cast<int64_t>(std::floor(std::sqrt(det))));
  if (factor > 1 && img.size(2) >= factor && img.size(3) >= factor) {
    // Box filter: pooled pixel i covers [k·i, k·i + k − 1], centre k·i + (k − 1)/2.
    img = F::avg_pool2d(img, F::AvgPool2dFuncOptions(factor).stride(factor));
    px = (px - (factor - 1) / 2.0) / static_cast<double>(factor);
    py = (py - (factor - 1) / 2.0) / static_cast<double>(factor);
  }
  const int64_t h = img.size(2), w = img.size(3);
  // align_corners = true: −1 and 1 are the centres of the first and last pixel.
  const auto gx = w > 1 ? px * (2.0 / (w - 1)) - 1 : torch::zeros_like(px);
  const auto gy = h > 1 ? py * (2.0 / (h - 1)) - 1 : torch::zeros_like(py);
  const auto g = torch::stack({gx, gy}, 1).view({1, height, width, 2}).to(torch::kFloat);
  const auto out = F::grid_sample(img, g,
                                  F::GridSampleFuncOptions()
                                      .mode(torch::kBilinear)
                                      .padding_mode(torch::kBorder)
                                      .align_corners(true));
  return out.view({1, height, width});
}

HomographyPairSource::HomographyPairSource(std::shared_ptr<const PhotoPack> photos,
                                           HomographyPairOptions options)
    : photos_(std::move(photos)), options_(std::move(options)) {
  options_.Check();
  RCM_CHECK(photos_ != nullptr && photos_->size() > 0,
            "HomographyPairSource needs at least one photo",
            photos_ != nullptr && !photos_->source.empty() ? " (pack " + photos_->source + ")"
                                                           : std::string());
}

int64_t HomographyPairSource::size() const { return photos_->size(); }

std::string HomographyPairSource::Describe() const {
  std::ostringstream os;
  os << "homography pairs: " << size() << " photos"
     << (photos_->source.empty() ? "" : " from " + photos_->source) << ", " << options_.width
     << "x" << options_.height << ", scale ";
  if (options_.min_scale > 1) {
    os << options_.min_scale << "x to ";
  } else {
    os << "up to ";
  }
  os << options_.max_scale << "x both ways, rotation ±"
     << options_.max_rotation_deg << " deg, perspective " << options_.max_perspective
     << ", photometric " << (options_.photometric ? "on" : "off");
  return os.str();
}

TrainingPair HomographyPairSource::Get(int64_t index, at::Generator& generator) const {
  return Generate(index, generator).pair;
}

GeneratedHomographyPair HomographyPairSource::Generate(int64_t index, at::Generator& generator) const {
  torch::NoGradGuard no_grad;
  RCM_CHECK(index >= 0 && index < size(), "pair index ", index, " is outside [0, ", size(), ")");
  const PackedPhoto& photo = photos_->photos[index];
  const int64_t ph = photo.pixels.size(0), pw = photo.pixels.size(1);
  if (std::min(ph, pw) < options_.min_photo_side) {
    RCM_THROW("photo ", photo.name, (photo.folder.empty() ? "" : " (in " + photo.folder + ")"),
              " is ", pw, "x", ph, ", too small for the crop: its shorter side must be at least ",
              "min_photo_side = ", options_.min_photo_side, " px");
  }
  const HomographyPairOptions& o = options_;
  const double w = o.width, h = o.height;
  const double hw = (w - 1) / 2.0, hh = (h - 1) / 2.0;

  Uniforms u(generator, 16);
  double scale = u.LogUniform(o.max_scale);  // image-1 zoom relative to image 0
  if (o.min_scale > 1) {
    // |log s| from [0, log max] onto [log min, log max], the direction kept.
    const double l = std::log(scale), lmax = std::log(o.max_scale), lmin = std::log(o.min_scale);
    const double magnitude = lmin + std::abs(l) / lmax * (lmax - lmin);
    scale = std::exp(l >= 0 ? magnitude : -magnitude);
  }
  const int wide = scale >= 1 ? 0 : 1;              // the view with the larger footprint
  const double zoom = std::max(scale, 1.0 / scale);
  double theta[2], pa[2], pb[2];
  for (int k = 0; k < 2; ++k) {
    theta[k] = u.Uniform(-o.max_rotation_deg, o.max_rotation_deg) * kPi / 180.0;
    pa[k] = u.Uniform(-o.max_perspective, o.max_perspective) / hw;
    pb[k] = u.Uniform(-o.max_perspective, o.max_perspective) / hh;
  }
  // Offset of the zoomed view's centre, in wide-view output pixels.
  const double off_x = u.Uniform(-o.max_translation, o.max_translation) * hw;
  const double off_y = u.Uniform(-o.max_translation, o.max_translation) * hh;
  // Photo pixels per output pixel: the zoomed view near native resolution.
  double f[2];
  f[1 - wide] = u.LogUniform(o.native_jitter);
  f[wide] = f[1 - wide] * zoom;
  const double u_cx = u.Next(), u_cy = u.Next();

  // View k, centred at the origin of the photo: output pixels → photo pixels.
  // A_k = T(offset_k) · R(θ_k)·f_k · P_k · T(−centre), P_k the perspective.
  auto view = [&](int k, double fk) {
    const Mat3 P = {1, 0, 0, 0, 1, 0, pa[k], pb[k], 1};
    Mat3 offset = Translation(0, 0);
    if (k != wide) {
      // The wide view's output offset, in photo pixels (its rotation applied).
      const auto o_photo =
          Apply(ScaleRotation(f[wide] * fk / f[k], theta[wide]), off_x, off_y);
      offset = Translation(o_photo[0], o_photo[1]);
    }
    return Mul(offset, Mul(ScaleRotation(fk, theta[k]), Mul(P, Translation(-hw, -hh))));
  };
  // Every coordinate of both views scales with f (about the wide centre), so
  // one rescale fits their joint bounding box into the photo exactly.
  auto bounds = [&](double s) {
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    for (int k = 0; k < 2; ++k) {
      const Mat3 a = view(k, f[k] * s);
      for (const auto& corner : {std::array<double, 2>{0, 0}, {w - 1, 0}, {0, h - 1}, {w - 1, h - 1}}) {
        const auto p = Apply(a, corner[0], corner[1]);
        x0 = std::min(x0, p[0]);
        x1 = std::max(x1, p[0]);
        y0 = std::min(y0, p[1]);
        y1 = std::max(y1, p[1]);
      }
    }
    return std::array<double, 4>{x0, x1, y0, y1};
  };
  auto b = bounds(1.0);
  const double fit = std::min({1.0, (pw - 1) / (b[1] - b[0]), (ph - 1) / (b[3] - b[2])}) * 0.999;
  f[0] *= fit;
  f[1] *= fit;
  b = bounds(1.0);
  // Centre: anywhere that keeps both views inside the photo.
  const double cx = -b[0] + u_cx * std::max(0.0, (pw - 1) - (b[1] - b[0]));
  const double cy = -b[2] + u_cy * std::max(0.0, (ph - 1) - (b[3] - b[2]));
  Mat3 A[2];
  for (int k = 0; k < 2; ++k) A[k] = Mul(Translation(cx, cy), view(k, f[k]));

  const auto pixels = photo.pixels.to(torch::kFloat) / 255.0;
  const auto A0 = ToTensor(A[0]), A1 = ToTensor(A[1]);
  auto image0 = WarpImage(pixels, A0, o.height, o.width);
  auto image1 = WarpImage(pixels, A1, o.height, o.width);
  if (o.photometric) {
    image0 = ApplyPhotometric(image0, o.photometric_options, generator);
    image1 = ApplyPhotometric(image1, o.photometric_options, generator);
  }
  auto H = torch::matmul(torch::inverse(A1), A0);
  H = H / H[2][2];

  GeneratedHomographyPair out;
  out.pair.image0 = image0.contiguous();
  out.pair.image1 = image1.contiguous();
  const ImageSize size{o.height, o.width};
  out.pair.geometry = PairGeometry::FromHomography(H, size, size);
  out.pair.name = photo.name;
  out.info.photo = index;
  out.info.scale = scale;
  out.info.photo_px_per_output_px[0] = f[0];
  out.info.photo_px_per_output_px[1] = f[1];
  return out;
}

}  // namespace rcm
