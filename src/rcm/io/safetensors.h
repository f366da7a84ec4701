// Reading and writing safetensors files, and strict loading of such tensors
// into LibTorch modules (there is no C++ load_state_dict).
//
// Format (https://github.com/huggingface/safetensors): an 8-byte little-endian
// u64 header length N, N bytes of JSON, then the data buffer. The JSON object
// maps each tensor name to {"dtype", "shape", "data_offsets": [begin, end]}
// (offsets relative to the start of the data buffer) and may hold a
// "__metadata__" object of string -> string.
#pragma once

#include <torch/torch.h>

#include <map>
#include <string>

namespace rcm {

// The contents of one safetensors file. std::map: sorted by key, so the
// result does not depend on the order of the header.
struct SafetensorsFile {
  std::map<std::string, torch::Tensor> tensors;
  std::map<std::string, std::string> metadata;
};

// Reads a whole safetensors file. Supported dtypes: F32, F16, BF16, F64, I64,
// I32, I16, I8, U8, BOOL. Tensors are CPU, contiguous, own their memory and
// keep their stored dtype. Throws rcm::Error naming the file (and the tensor
// key where there is one) on a missing or unreadable file, a truncated file, a
// bad header length, unparsable JSON, an unknown dtype, a bad shape, offsets
// outside the data buffer or overlapping, or a byte size that does not match
// the shape and dtype.
SafetensorsFile ReadSafetensors(const std::string& path);

// The same checks on a file's bytes already in memory (`name` in errors): what
// ReadSafetensors does after reading the file, and the fuzz target's entry.
SafetensorsFile ParseSafetensors(const std::string& bytes, const std::string& name);

// Writes `tensors` (any supported dtype, any device, any strides: they are
// copied to contiguous CPU memory) and `metadata` to `path`. The header is
// padded with spaces to a multiple of 8 bytes and data is laid out in key
// order. Writes `path + ".tmp"` first and renames it over `path`, so a crash
// never leaves a half-written file at `path`. Throws rcm::Error on an
// undefined tensor, an unsupported dtype, the reserved key "__metadata__", an
// empty key, or an I/O failure.
void WriteSafetensors(const std::string& path, const std::map<std::string, torch::Tensor>& tensors,
                      const std::map<std::string, std::string>& metadata = {});

// The safetensors name of a dtype ("F32", "I64", ...); throws rcm::Error for
// a dtype the format (as supported here) cannot store.
std::string SafetensorsDtypeName(torch::Dtype dtype);

// Copies `tensors` into the parameters and buffers of `module` (recursively,
// names as module.named_parameters()/named_buffers() give them), strictly:
// every module key must be present with exactly the same shape, and every key
// of `tensors` must be used; otherwise rcm::Error naming the key(s), the
// expected and found shapes, and `source_name` (typically the weights file).
// Nothing is copied unless everything matches. Values are converted to the
// parameter's dtype and device (F16/BF16 upcast to F32 exactly); a floating
// tensor for an integer buffer (or the reverse, or bool for non-bool) is an
// error, and so is a floating tensor holding NaN or Inf (naming it). Runs
// under torch::NoGradGuard.
void LoadStateDict(torch::nn::Module& module, const std::map<std::string, torch::Tensor>& tensors,
                   const std::string& source_name);

// Detached clones of every parameter and buffer of `module` (recursively),
// keyed like LoadStateDict expects; ready for WriteSafetensors.
std::map<std::string, torch::Tensor> StateDict(const torch::nn::Module& module);

// Converts the floating-point tensors of `tensors` to the floating dtype
// `dtype` (e.g. torch::kHalf for smaller model files); integer and bool
// tensors are returned unchanged. Throws rcm::Error if `dtype` is not floating.
std::map<std::string, torch::Tensor> ToDtype(const std::map<std::string, torch::Tensor>& tensors,
                                             torch::Dtype dtype);

}  // namespace rcm
