#include "controller/journal.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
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
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode))
    throw std::runtime_error(path + ": the journal is not a regular file");
  bool ends_with_newline = true;
  {
    std::ifstream in(path, std::ios::binary);
    std::string line;
    uint64_t line_no = 0;
    while (std::getline(in, line)) {
      ++line_no;
      ends_with_newline = !in.eof();
      if (line.empty()) continue;
      try {
        const auto j = nlohmann::json::parse(line);
        if (!j.is_object()) throw std::invalid_argument("not an object");
        ++c_.lines;
        ++c_.attempts;
        if (j.value("success", false)) ++c_.picks;
        else ++c_.failures;
      } catch (const std::exception&) {
        // A line cut by a crash mid-write (or one that a cut line was glued to): not a
        // completed pick.
        ++c_.torn_lines;
        spdlog::warn("journal {}: line {} is not a complete record ({} bytes); skipped", path, line_no, line.size());
      }
    }
  }
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(path + ": cannot open the journal: " + std::strerror(errno));
  // The last line, complete or torn, must not glue onto the next record.
  if (!ends_with_newline) torn_tail_ = true;
}

Journal::~Journal() {
  if (fd_ >= 0) ::close(fd_);
}

bool Journal::writeLine(const std::string& line) {
  if (unsynced_) {  // written before, its fsync failed: only the fsync is repeated
    if (::fsync(fd_) != 0) {
      error_ = std::string("fsync failed: ") + std::strerror(errno);
      return false;
    }
    unsynced_ = false;
    return true;
  }
  if (torn_tail_) {
    if (::write(fd_, "\n", 1) != 1) {
      error_ = std::string("write failed: ") + std::strerror(errno);
      return false;
    }
    torn_tail_ = false;
  }
  std::size_t off = 0;
  while (off < line.size()) {
    ssize_t n = 0;
    if (inject_failures_ > 0) {
      --inject_failures_;
      n = off == 0 ? ::write(fd_, line.data(), line.size() / 2) : 0;
      if (n > 0) off += static_cast<std::size_t>(n);
      errno = EIO;
      n = -1;
    } else {
      n = ::write(fd_, line.data() + off, line.size() - off);
    }
    if (n < 0) {
      if (errno == EINTR) continue;
      error_ = std::string("write failed: ") + std::strerror(errno);
      if (off > 0) torn_tail_ = true;  // part of the line is on disk: the retry ends it first
      return false;
    }
    off += static_cast<std::size_t>(n);
  }
  if (::fsync(fd_) != 0) {
    error_ = std::string("fsync failed: ") + std::strerror(errno);
    unsynced_ = true;
    return false;
  }
  return true;
}

bool Journal::append(const std::string& json_line, bool success) {
  pending_.push_back({json_line + "\n", success});
  return flushPending();
}

bool Journal::flushPending() {
  while (!pending_.empty()) {
    const Record& r = pending_.front();
    if (!writeLine(r.line)) {
      ++c_.write_errors;
      return false;
    }
    ++c_.lines;
    ++c_.attempts;
    if (r.success) ++c_.picks;
    else ++c_.failures;
    pending_.pop_front();
  }
  return true;
}

uint64_t Journal::nextPick() const {
  uint64_t n = c_.picks + 1;
  for (const auto& r : pending_) n += r.success ? 1 : 0;
  return n;
}

std::string Journal::pendingText() const {
  std::string s;
  for (const auto& r : pending_) s += r.line;
  return s;
}

}  // namespace cell
