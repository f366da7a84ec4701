// The page's files (src/rcm/serve/web/), built into the binary by
// cmake/embed_files.cmake so that `rcm serve` needs nothing beside it.
#pragma once

#include <cstddef>
#include <vector>

namespace rcm {

struct WebAsset {
  // URL path ("/index.html", "/app.js", "/style.css").
  const char* path;
  const char* content_type;
  const unsigned char* data;
  std::size_t size;
};

// Every file of web/, in name order (generated web_assets.cc).
const std::vector<WebAsset>& WebAssets();

}  // namespace rcm
