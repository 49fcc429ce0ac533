#pragma once
// Output paths checked before a tool starts its work: the folder exists and may be written,
// and the path is not a folder. An empty answer means fine.
#include <unistd.h>

#include <filesystem>
#include <string>

namespace cell::io {

inline std::string outputPathProblem(const std::string& path) {
  namespace fs = std::filesystem;
  if (path.empty()) return "no path given";
  std::error_code ec;
  if (fs::is_directory(path, ec)) return path + ": is a directory";
  fs::path parent = fs::path(path).parent_path();
  if (parent.empty()) parent = ".";
  if (!fs::is_directory(parent, ec)) return path + ": the folder " + parent.string() + " does not exist";
  if (fs::exists(path, ec) ? ::access(path.c_str(), W_OK) != 0 : ::access(parent.c_str(), W_OK | X_OK) != 0)
    return path + ": not writable";
  return "";
}

}  // namespace cell::io
