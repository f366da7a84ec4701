#include "rcm/io/safetensors.h"
#include "rcm/io/safetensors_metadata.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <utility>
#include <vector>

#include "rcm/util/check.h"

namespace rcm {
namespace {

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "safetensors I/O assumes a little-endian host (the format is little-endian)"
#endif

using json = nlohmann::json;

// A header longer than this is not a real file (the spec's own limit is 100 MB).
constexpr std::uint64_t kMaxHeaderBytes = 100ull * 1000 * 1000;
constexpr const char* kMetadataKey = "__metadata__";

struct DtypeInfo {
  const char* name;
  torch::Dtype dtype;
  std::size_t itemsize;
};

constexpr DtypeInfo kDtypes[] = {
    {"F32", torch::kFloat32, 4}, {"F16", torch::kFloat16, 2}, {"BF16", torch::kBFloat16, 2},
    {"F64", torch::kFloat64, 8}, {"I64", torch::kInt64, 8},   {"I32", torch::kInt32, 4},
    {"I16", torch::kInt16, 2},   {"I8", torch::kInt8, 1},     {"U8", torch::kUInt8, 1},
    {"BOOL", torch::kBool, 1},
};

const DtypeInfo* FindDtype(const std::string& name) {
  for (const auto& info : kDtypes) {
    if (name == info.name) return &info;
  }
  return nullptr;
}

const DtypeInfo* FindDtype(torch::Dtype dtype) {
  for (const auto& info : kDtypes) {
    if (dtype == info.dtype) return &info;
  }
  return nullptr;
}

std::string SupportedDtypes() {
  std::string s;
  for (const auto& info : kDtypes) {
    if (!s.empty()) s += ", ";
    s += info.name;
  }
  return s;
}

std::string ShapeString(torch::IntArrayRef shape) {
  std::string s = "[";
  for (std::size_t i = 0; i < shape.size(); ++i) {
    if (i > 0) s += ", ";
    s += std::to_string(shape[i]);
  }
  return s + "]";
}

// "a, b, c, d, e and 3 more"
std::string KeyList(const std::vector<std::string>& keys, std::size_t max_listed = 5) {
  std::string s;
  for (std::size_t i = 0; i < keys.size() && i < max_listed; ++i) {
    if (i > 0) s += ", ";
    s += "'" + keys[i] + "'";
  }
  if (keys.size() > max_listed) s += " and " + std::to_string(keys.size() - max_listed) + " more";
  return s;
}

// The JSON header [begin, end) of `file` as an object, rejecting duplicate
// top-level keys (nlohmann would keep only one).
json ParseHeader(const char* begin, const char* end, const std::string& file) {
  std::set<std::string> seen_keys;
  std::string duplicate_key;
  const json::parser_callback_t on_event = [&](int depth, json::parse_event_t event, json& parsed) {
    if (event == json::parse_event_t::key && depth == 1 && parsed.is_string()) {
      const auto& key = parsed.get_ref<const std::string&>();
      if (!seen_keys.insert(key).second && duplicate_key.empty()) duplicate_key = key;
    }
    return true;
  };
  json header;
  try {
    header = json::parse(begin, end, on_event);
  } catch (const json::exception& e) {
    RCM_THROW(file, " has a header that is not valid JSON: ", e.what());
  }
  if (!header.is_object()) {
    RCM_THROW(file, " has a JSON header that is not an object (it is ", header.type_name(), ")");
  }
  if (!duplicate_key.empty()) RCM_THROW(file, ": key '", duplicate_key, "' appears twice");
  return header;
}

// The header's "__metadata__" value as string entries.
std::map<std::string, std::string> ParseMetadata(const json& value, const std::string& file) {
  if (!value.is_object()) {
    RCM_THROW(file, ": __metadata__ is not an object (it is ", value.type_name(), ")");
  }
  std::map<std::string, std::string> metadata;
  for (const auto& [key, entry] : value.items()) {
    if (!entry.is_string()) {
      RCM_THROW(file, ": __metadata__ entry '", key, "' is not a string (it is ", entry.type_name(),
                ")");
    }
    metadata[key] = entry.get<std::string>();
  }
  return metadata;
}

// Reads a whole file; throws naming `path`.
std::string ReadWholeFile(const std::string& path) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) {
    RCM_THROW("safetensors file '", path, "' does not exist");
  }
  if (std::filesystem::is_directory(status)) {
    RCM_THROW("safetensors file '", path, "' is a directory, not a file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) RCM_THROW("safetensors file '", path, "' cannot be opened for reading");
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) RCM_THROW("safetensors file '", path, "' cannot be read (tellg failed)");
  in.seekg(0, std::ios::beg);
  std::string bytes(static_cast<std::size_t>(size), '\0');
  if (size > 0 && !in.read(bytes.data(), size)) {
    RCM_THROW("safetensors file '", path, "' cannot be read (read ", in.gcount(), " of ", size,
              " bytes)");
  }
  return bytes;
}

std::uint64_t ReadU64LittleEndian(const char* p) {
  std::uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(p[i]);
  return v;
}

void AppendU64LittleEndian(std::uint64_t v, std::string* out) {
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

// A JSON value that is a non-negative integer fitting int64, or nullopt.
bool AsNonNegativeInt(const json& v, std::uint64_t* out) {
  if (v.is_number_unsigned()) {
    *out = v.get<std::uint64_t>();
    return *out <= static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
  }
  if (v.is_number_integer()) {
    const auto i = v.get<std::int64_t>();
    if (i < 0) return false;
    *out = static_cast<std::uint64_t>(i);
    return true;
  }
  return false;
}

struct Entry {
  std::string key;
  const DtypeInfo* dtype = nullptr;
  std::vector<std::int64_t> shape;
  std::uint64_t begin = 0;
  std::uint64_t end = 0;
};

}  // namespace

std::string SafetensorsDtypeName(torch::Dtype dtype) {
  const DtypeInfo* info = FindDtype(dtype);
  if (info == nullptr) {
    RCM_THROW("dtype ", c10::toString(dtype),
              " cannot be stored in safetensors (supported: ", SupportedDtypes(), ")");
  }
  return info->name;
}

SafetensorsFile ReadSafetensors(const std::string& path) {
  return ParseSafetensors(ReadWholeFile(path), path);
}

std::map<std::string, std::string> ReadSafetensorsMetadata(const std::string& path) {
  const std::string file = "safetensors file '" + path + "'";
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) RCM_THROW(file, " does not exist");
  std::ifstream in(path, std::ios::binary);
  char length[8];
  if (!in.read(length, 8)) RCM_THROW(file, " is truncated: shorter than the 8-byte header length");
  const std::uint64_t header_len = ReadU64LittleEndian(length);
  const std::uint64_t size = std::filesystem::file_size(path, ec);
  if (ec || header_len > kMaxHeaderBytes || header_len > size - 8) {
    RCM_THROW(file, " has a bad header length ", header_len, " for its ", size,
              " bytes; not a safetensors file?");
  }
  std::string header(static_cast<std::size_t>(header_len), '\0');
  if (!in.read(header.data(), static_cast<std::streamsize>(header_len))) {
    RCM_THROW(file, ": cannot read its ", header_len, "-byte header");
  }
  const json parsed = ParseHeader(header.data(), header.data() + header.size(), file);
  const auto it = parsed.find(kMetadataKey);
  if (it == parsed.end()) return {};
  return ParseMetadata(*it, file);
}

SafetensorsFile ParseSafetensors(const std::string& bytes, const std::string& path) {
  const std::string file = "safetensors file '" + path + "'";

  if (bytes.size() < 8) {
    RCM_THROW(file, " is truncated: ", bytes.size(),
              " bytes, shorter than the 8-byte header length");
  }
  const std::uint64_t header_len = ReadU64LittleEndian(bytes.data());
  if (header_len > kMaxHeaderBytes) {
    RCM_THROW(file, " has an absurd header length ", header_len, " (more than ", kMaxHeaderBytes,
              " bytes); not a safetensors file?");
  }
  if (header_len > bytes.size() - 8) {
    RCM_THROW(file, " is truncated: header length ", header_len, " is larger than the ",
              bytes.size() - 8, " bytes that follow it");
  }
  const char* header_begin = bytes.data() + 8;
  const char* header_end = header_begin + header_len;
  const char* data = header_end;
  const std::uint64_t data_size = bytes.size() - 8 - header_len;

  const json header = ParseHeader(header_begin, header_end, file);

  SafetensorsFile result;
  std::vector<Entry> entries;
  entries.reserve(header.size());
  for (const auto& [key, value] : header.items()) {
    if (key == kMetadataKey) {
      result.metadata = ParseMetadata(value, file);
      continue;
    }
    const std::string where = file + ": tensor '" + key + "'";
    if (!value.is_object()) RCM_THROW(where, " is not a JSON object");

    Entry entry;
    entry.key = key;
    const auto dtype_it = value.find("dtype");
    if (dtype_it == value.end() || !dtype_it->is_string()) {
      RCM_THROW(where, " has no string \"dtype\"");
    }
    const std::string dtype_name = dtype_it->get<std::string>();
    entry.dtype = FindDtype(dtype_name);
    if (entry.dtype == nullptr) {
      RCM_THROW(where, " has unknown dtype '", dtype_name, "' (supported: ", SupportedDtypes(),
                ")");
    }

    const auto shape_it = value.find("shape");
    if (shape_it == value.end() || !shape_it->is_array()) {
      RCM_THROW(where, " has no \"shape\" list");
    }
    // Element count, saturating at max() on overflow (then the size check fails).
    std::uint64_t numel = 1;
    bool overflow = false;
    for (const auto& dim : *shape_it) {
      std::uint64_t d = 0;
      if (!AsNonNegativeInt(dim, &d)) {
        RCM_THROW(where, " has a bad shape ", shape_it->dump(),
                  " (must be a list of non-negative ints)");
      }
      entry.shape.push_back(static_cast<std::int64_t>(d));
      if (d == 0) {
        numel = 0;
        overflow = false;
      } else if (numel != 0 && !overflow) {
        if (numel > std::numeric_limits<std::uint64_t>::max() / d) {
          overflow = true;
        } else {
          numel *= d;
        }
      }
    }

    const auto offsets_it = value.find("data_offsets");
    if (offsets_it == value.end() || !offsets_it->is_array() || offsets_it->size() != 2 ||
        !AsNonNegativeInt((*offsets_it)[0], &entry.begin) ||
        !AsNonNegativeInt((*offsets_it)[1], &entry.end)) {
      RCM_THROW(where, " has bad data_offsets ",
                offsets_it == value.end() ? std::string("(missing)") : offsets_it->dump(),
                " (must be [begin, end], non-negative ints)");
    }
    if (entry.begin > entry.end) {
      RCM_THROW(where, " has data_offsets [", entry.begin, ", ", entry.end, "] with begin > end");
    }
    if (entry.end > data_size) {
      RCM_THROW(where, " has data_offsets [", entry.begin, ", ", entry.end,
                "] outside the data buffer of ", data_size, " bytes (file truncated?)");
    }
    const std::uint64_t nbytes = entry.end - entry.begin;
    const std::uint64_t itemsize = entry.dtype->itemsize;
    if (overflow || numel > std::numeric_limits<std::uint64_t>::max() / itemsize ||
        numel * itemsize != nbytes) {
      RCM_THROW(where, " has shape ", ShapeString(entry.shape), " and dtype ", dtype_name, " (",
                overflow ? std::string("too many") : std::to_string(numel * itemsize),
                " bytes) but data_offsets [", entry.begin, ", ", entry.end, "] span ", nbytes,
                " bytes");
    }
    entries.push_back(std::move(entry));
  }

  // No two non-empty tensors may share bytes.
  std::vector<const Entry*> by_offset;
  for (const auto& e : entries) {
    if (e.end > e.begin) by_offset.push_back(&e);
  }
  std::sort(by_offset.begin(), by_offset.end(),
            [](const Entry* a, const Entry* b) { return a->begin < b->begin; });
  for (std::size_t i = 1; i < by_offset.size(); ++i) {
    const Entry& prev = *by_offset[i - 1];
    const Entry& cur = *by_offset[i];
    if (cur.begin < prev.end) {
      RCM_THROW(file, ": tensors '", prev.key, "' [", prev.begin, ", ", prev.end, ") and '",
                cur.key, "' [", cur.begin, ", ", cur.end, ") overlap in the data buffer");
    }
  }

  for (const auto& e : entries) {
    torch::Tensor t = torch::empty(e.shape, torch::TensorOptions().dtype(e.dtype->dtype));
    const std::size_t nbytes = e.end - e.begin;
    if (nbytes > 0) {
      const char* src = data + e.begin;
      if (e.dtype->dtype == torch::kBool) {
        for (std::size_t i = 0; i < nbytes; ++i) {
          if (static_cast<unsigned char>(src[i]) > 1) {
            RCM_THROW(file, ": tensor '", e.key, "' is BOOL but holds byte value ",
                      static_cast<int>(static_cast<unsigned char>(src[i])), " at element ", i);
          }
        }
      }
      std::memcpy(t.data_ptr(), src, nbytes);
    }
    result.tensors.emplace(e.key, std::move(t));
  }
  return result;
}

void WriteSafetensors(const std::string& path, const std::map<std::string, torch::Tensor>& tensors,
                      const std::map<std::string, std::string>& metadata) {
  const std::string file = "safetensors file '" + path + "'";
  // Contiguous CPU copies, in key order (std::map).
  std::vector<std::pair<const std::string*, torch::Tensor>> cpu;
  cpu.reserve(tensors.size());
  json header = json::object();
  std::uint64_t offset = 0;
  for (const auto& [key, tensor] : tensors) {
    if (key.empty()) RCM_THROW("cannot write ", file, ": a tensor has an empty key");
    if (key == kMetadataKey) {
      RCM_THROW("cannot write ", file, ": '", kMetadataKey,
                "' is reserved and cannot name a tensor");
    }
    if (!tensor.defined()) RCM_THROW("cannot write ", file, ": tensor '", key, "' is undefined");
    const DtypeInfo* info = FindDtype(tensor.scalar_type());
    if (info == nullptr) {
      RCM_THROW("cannot write ", file, ": tensor '", key, "' has dtype ",
                c10::toString(tensor.scalar_type()),
                ", which safetensors cannot store (supported: ", SupportedDtypes(), ")");
    }
    torch::Tensor t = tensor.detach().to(torch::kCPU).contiguous();
    const std::uint64_t nbytes = static_cast<std::uint64_t>(t.numel()) * info->itemsize;
    header[key] = {{"dtype", info->name},
                   {"shape", t.sizes().vec()},
                   {"data_offsets", {offset, offset + nbytes}}};
    offset += nbytes;
    cpu.emplace_back(&key, std::move(t));
  }
  if (!metadata.empty()) header[kMetadataKey] = metadata;

  std::string header_text;
  try {
    header_text = header.dump();
  } catch (const json::exception& e) {
    RCM_THROW("cannot write ", file, ": a key or metadata string is not valid UTF-8: ", e.what());
  }
  header_text.append((8 - header_text.size() % 8) % 8, ' ');
  std::string prefix;
  AppendU64LittleEndian(header_text.size(), &prefix);

  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) RCM_THROW("cannot write ", file, ": cannot open '", tmp, "' for writing");
    out.write(prefix.data(), static_cast<std::streamsize>(prefix.size()));
    out.write(header_text.data(), static_cast<std::streamsize>(header_text.size()));
    for (const auto& [key, t] : cpu) {
      const auto nbytes = static_cast<std::streamsize>(t.numel() * t.element_size());
      if (nbytes > 0) out.write(static_cast<const char*>(t.data_ptr()), nbytes);
    }
    out.close();
    if (!out) {
      std::error_code ec;
      std::filesystem::remove(tmp, ec);
      RCM_THROW("cannot write ", file, ": writing '", tmp, "' failed (disk full?)");
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    RCM_THROW("cannot write ", file, ": renaming '", tmp, "' failed: ", ec.message());
  }
}

void LoadStateDict(torch::nn::Module& module, const std::map<std::string, torch::Tensor>& tensors,
                   const std::string& source_name) {
  // Parameters, then buffers; both in the module's registration order.
  std::vector<std::pair<std::string, torch::Tensor>> targets;
  for (const auto& item : module.named_parameters(/*recurse=*/true)) {
    targets.emplace_back(item.key(), item.value());
  }
  for (const auto& item : module.named_buffers(/*recurse=*/true)) {
    targets.emplace_back(item.key(), item.value());
  }

  // Validate everything before copying anything.
  std::vector<std::string> missing;
  std::set<std::string> used;
  for (const auto& [key, target] : targets) {
    if (!target.defined()) continue;  // an unset optional parameter (e.g. no bias)
    const auto it = tensors.find(key);
    if (it == tensors.end()) {
      missing.push_back(key);
      continue;
    }
    used.insert(key);
    const torch::Tensor& source = it->second;
    if (!source.defined())
      RCM_THROW("weights '", source_name, "': tensor '", key, "' is undefined");
    if (source.sizes() != target.sizes()) {
      RCM_THROW("weights '", source_name, "': tensor '", key, "' has shape ",
                ShapeString(source.sizes()), " but the model expects ",
                ShapeString(target.sizes()));
    }
    const bool source_float = source.is_floating_point();
    const bool target_float = target.is_floating_point();
    // NaN or Inf weights would load and make every score NaN: the matcher
    // would then silently find nothing.
    if (source_float && !torch::isfinite(source).all().item<bool>()) {
      const auto bad = (~torch::isfinite(source)).sum().item<int64_t>();
      RCM_THROW("weights '", source_name, "': tensor '", key, "' holds ", bad,
                " NaN or infinite value(s)");
    }
    const bool source_bool = source.scalar_type() == torch::kBool;
    const bool target_bool = target.scalar_type() == torch::kBool;
    if (source_float != target_float || source_bool != target_bool) {
      RCM_THROW("weights '", source_name, "': tensor '", key, "' has dtype ",
                c10::toString(source.scalar_type()), " but the model expects ",
                c10::toString(target.scalar_type()), " (no float/integer/bool conversion)");
    }
  }
  if (!missing.empty()) {
    RCM_THROW("weights '", source_name, "' lack ", missing.size(),
              " tensor(s) the model needs: ", KeyList(missing));
  }
  std::vector<std::string> unexpected;
  for (const auto& [key, tensor] : tensors) {
    if (used.count(key) == 0) unexpected.push_back(key);
  }
  if (!unexpected.empty()) {
    RCM_THROW("weights '", source_name, "' hold ", unexpected.size(),
              " tensor(s) the model does not have (unexpected keys): ", KeyList(unexpected));
  }

  torch::NoGradGuard no_grad;
  for (auto& [key, target] : targets) {
    if (target.defined()) target.copy_(tensors.at(key));
  }
}

std::map<std::string, torch::Tensor> StateDict(const torch::nn::Module& module) {
  std::map<std::string, torch::Tensor> result;
  for (const auto& item : module.named_parameters(/*recurse=*/true)) {
    if (item.value().defined()) result[item.key()] = item.value().detach().clone();
  }
  for (const auto& item : module.named_buffers(/*recurse=*/true)) {
    if (item.value().defined()) result[item.key()] = item.value().detach().clone();
  }
  return result;
}

std::map<std::string, torch::Tensor> ToDtype(const std::map<std::string, torch::Tensor>& tensors,
                                             torch::Dtype dtype) {
  if (!c10::isFloatingType(dtype)) {
    RCM_THROW("ToDtype: target dtype ", c10::toString(dtype), " is not a floating-point dtype");
  }
  std::map<std::string, torch::Tensor> result;
  for (const auto& [key, tensor] : tensors) {
    if (!tensor.defined()) RCM_THROW("ToDtype: tensor '", key, "' is undefined");
    result[key] = tensor.is_floating_point() ? tensor.to(dtype) : tensor;
  }
  return result;
}

}  // namespace rcm
