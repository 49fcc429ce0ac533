#pragma once
// Writing a tool's output: the whole text or an error naming the path (the tool's run guard
// turns the exception into one line and exit status 1). Paths were checked before the work
// started (cli::PathKind::Output); this catches what went wrong since (a full disk).
#include <fstream>
#include <stdexcept>
#include <string>

namespace cell::io {

inline void writeText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw std::runtime_error(path + ": cannot open for writing");
  out << text;
  out.flush();
  if (!out) throw std::runtime_error(path + ": write failed");
}

}  // namespace cell::io
