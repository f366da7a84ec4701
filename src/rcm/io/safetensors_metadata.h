// The "__metadata__" of a safetensors file, from its header alone: what a
// tool needs to know about a weights file (its calibrated threshold, its
// step) without reading its tensors. No LibTorch here (rcm/io/safetensors.h
// reads the tensors).
#pragma once

#include <map>
#include <string>

namespace rcm {

// Reads the 8-byte length and the JSON header of `path` and returns its
// "__metadata__" entries (empty when there are none). Throws rcm::Error
// naming the file on a missing or unreadable file, a bad header length,
// unparsable JSON, or metadata that is not an object of strings.
std::map<std::string, std::string> ReadSafetensorsMetadata(const std::string& path);

}  // namespace rcm
