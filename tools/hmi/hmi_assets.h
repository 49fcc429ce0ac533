#pragma once
// The page's files (tools/hmi/www/), built into cell-hmi so that nothing is read from disk or
// the network at run time.
#include <cstddef>

namespace cell::hmi {

struct Asset {
  const char* path;  ///< as requested, e.g. "/index.html"
  const char* type;  ///< Content-Type
  const unsigned char* data;
  std::size_t size;
};

extern const Asset kAssets[];
extern const std::size_t kAssetCount;

}  // namespace cell::hmi
