#include "controller/journal.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace cell {

Journal::Journal(const std::string& path) : path_(path) {
  const auto parent = std::filesystem::path(path).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  {
    std::ifstream in(path);
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty()) continue;
      try {
        const auto j = nlohmann::json::parse(line);
        ++c_.lines;
        ++c_.attempts;
        if (j.value("success", false)) ++c_.picks;
        else ++c_.failures;
      } catch (const nlohmann::json::exception&) {
        ++c_.torn_lines;  // a line cut by a crash mid-write: not a completed pick
      }
    }
  }
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(path + ": cannot open the journal: " + std::strerror(errno));
  // A torn last line must not glue onto the next record.
  if (c_.torn_lines > 0 && ::write(fd_, "\n", 1) != 1) throw std::runtime_error(path + ": write failed");
}

Journal::~Journal() {
  if (fd_ >= 0) ::close(fd_);
}

void Journal::append(const std::string& json_line, bool success) {
  const std::string line = json_line + "\n";
  std::size_t off = 0;
  while (off < line.size()) {
    const ssize_t n = ::write(fd_, line.data() + off, line.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(path_ + ": journal write failed: " + std::strerror(errno));
    }
    off += static_cast<std::size_t>(n);
  }
  if (::fsync(fd_) != 0) throw std::runtime_error(path_ + ": fsync failed: " + std::strerror(errno));
  ++c_.lines;
  ++c_.attempts;
  if (success) ++c_.picks;
  else ++c_.failures;
}

}  // namespace cell
