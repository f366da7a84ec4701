#include "rcm/sfm/exif.h"

#include <algorithm>
#include <cstdint>
#include <fstream>
#include <map>
#include <vector>

namespace rcm {

namespace {

// A TIFF structure (the EXIF payload) with bounds-checked reads.
class Tiff {
 public:
  explicit Tiff(std::vector<uint8_t> d) : d_(std::move(d)) {
    if (d_.size() >= 8) little_ = d_[0] == 'I' && d_[1] == 'I';
  }
  bool Ok() const {
    return d_.size() >= 8 && ((d_[0] == 'I' && d_[1] == 'I') || (d_[0] == 'M' && d_[1] == 'M'));
  }
  bool U16(size_t at, uint32_t& v) const {
    if (at + 2 > d_.size()) return false;
    v = little_ ? d_[at] | d_[at + 1] << 8 : d_[at] << 8 | d_[at + 1];
    return true;
  }
  bool U32(size_t at, uint32_t& v) const {
    if (at + 4 > d_.size()) return false;
    uint32_t a = 0, b = 0;
    U16(at, a), U16(at + 2, b);
    v = little_ ? (b << 16 | a) : (a << 16 | b);
    return true;
  }
  // Tag -> (type, count, value offset or inline value position).
  struct Entry {
    uint32_t type = 0, count = 0;
    size_t value_at = 0;
  };
  std::map<uint32_t, Entry> Ifd(size_t at) const {
    std::map<uint32_t, Entry> out;
    uint32_t n = 0;
    if (!U16(at, n) || n > 1000) return out;
    for (uint32_t i = 0; i < n; ++i) {
      const size_t e = at + 2 + 12 * i;
      uint32_t tag, type, count, value;
      if (!U16(e, tag) || !U16(e + 2, type) || !U32(e + 4, count) || !U32(e + 8, value)) break;
      const size_t unit = type == 3 ? 2 : type == 4 ? 4 : type == 5 ? 8 : 1;
      Entry entry{type, count, unit * count <= 4 ? e + 8 : value};
      out[tag] = entry;
    }
    return out;
  }
  // A SHORT, LONG or RATIONAL entry as a number.
  bool Number(const Entry& e, double& v) const {
    uint32_t a = 0, b = 0;
    if (e.type == 3 && U16(e.value_at, a)) return v = a, true;
    if (e.type == 4 && U32(e.value_at, a)) return v = a, true;
    if (e.type == 5 && U32(e.value_at, a) && U32(e.value_at + 4, b) && b != 0) {
      return v = static_cast<double>(a) / b, true;
    }
    return false;
  }
  bool FirstIfd(size_t& at) const {
    uint32_t v;
    if (!U32(4, v)) return false;
    at = v;
    return true;
  }

 private:
  std::vector<uint8_t> d_;
  bool little_ = false;
};

// The EXIF APP1 payload (after "Exif\0\0") of a JPEG, or empty.
std::vector<uint8_t> ExifPayload(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  uint8_t soi[2];
  if (!in.read(reinterpret_cast<char*>(soi), 2) || soi[0] != 0xFF || soi[1] != 0xD8) return {};
  for (int segments = 0; segments < 64; ++segments) {
    uint8_t h[4];
    if (!in.read(reinterpret_cast<char*>(h), 4) || h[0] != 0xFF) return {};
    const size_t len = (h[2] << 8) | h[3];
    if (len < 2) return {};
    if (h[1] == 0xDA || h[1] == 0xD9) return {};  // image data: no EXIF before it
    std::vector<uint8_t> body(len - 2);
    if (!in.read(reinterpret_cast<char*>(body.data()), body.size())) return {};
    if (h[1] == 0xE1 && body.size() > 6 && std::equal(body.begin(), body.begin() + 6,
                                                      "Exif\0\0")) {
      return std::vector<uint8_t>(body.begin() + 6, body.end());
    }
  }
  return {};
}

}  // namespace

std::optional<double> ExifFocalLengthPixels(const std::filesystem::path& path, int width,
                                            int height) {
  const Tiff tiff(ExifPayload(path));
  size_t ifd0 = 0;
  if (!tiff.Ok() || !tiff.FirstIfd(ifd0)) return std::nullopt;
  const auto main = tiff.Ifd(ifd0);
  const auto exif_ptr = main.find(0x8769);
  uint32_t exif_at = 0;
  if (exif_ptr == main.end() || !tiff.U32(exif_ptr->second.value_at, exif_at)) return std::nullopt;
  const auto exif = tiff.Ifd(exif_at);
  const double long_side = std::max(width, height);
  double v = 0;
  if (const auto it = exif.find(0xA405); it != exif.end() && tiff.Number(it->second, v) && v > 0) {
    return v / 36.0 * long_side;  // 35 mm equivalent: the long side spans 36 mm
  }
  double f = 0, xres = 0, unit = 2;
  const auto fl = exif.find(0x920A), xr = exif.find(0xA20E), un = exif.find(0xA210);
  if (fl == exif.end() || xr == exif.end() || !tiff.Number(fl->second, f) ||
      !tiff.Number(xr->second, xres) || f <= 0 || xres <= 0) {
    return std::nullopt;
  }
  if (un != exif.end()) tiff.Number(un->second, unit);
  const double mm_per_unit = unit == 3 ? 10.0 : unit == 4 ? 1.0 : unit == 5 ? 0.001 : 25.4;
  // FocalPlaneXResolution is per unit in the sensor plane, for the original
  // (EXIF) image width; the stored image may be smaller.
  double exif_width = 0;
  if (const auto pw = exif.find(0xA002); pw != exif.end()) tiff.Number(pw->second, exif_width);
  const double pixels_per_mm = xres / mm_per_unit;
  const double px = f * pixels_per_mm;
  return exif_width > 0 ? px * width / exif_width : px;
}

}  // namespace rcm
