#include "controller/journal.h"

#include "common/clock.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace cell {

JournalState readJournal(const std::string& path) {
  JournalState st;
  std::ifstream in(path, std::ios::binary);
  std::string line;
  uint64_t line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    st.ends_with_newline = !in.eof();
    if (line.empty()) continue;
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
      if (!j.is_object()) throw std::invalid_argument("not an object");
    } catch (const std::exception&) {
      // A line cut by a crash mid-write (or one that a cut line was glued to): not a
      // completed pick.
      ++st.segment.torn_lines;
      spdlog::warn("journal {}: line {} is not a complete record ({} bytes); skipped", path, line_no, line.size());
      continue;
    }
    ++st.segment.lines;
    if (j.contains("segment")) {
      ++st.segments;
      st.segment = JournalCounters{};
      st.bin = j.value("bin", "");
      st.bin_finished = false;
      continue;
    }
    if (j.contains("event")) {
      const std::string e = j.value("event", "");
      if (e == "bin_empty") st.bin_finished = true;
      if (e == "part_on_gripper") {
        st.part_on_gripper = true;
        st.gripper_reason = j.value("reason", "");
      }
      if (e == "gripper_cleared") st.part_on_gripper = false;
      continue;
    }
    ++st.records;
    ++st.segment.attempts;
    if (j.value("success", false)) ++st.segment.picks;
    else ++st.segment.failures;
  }
  return st;
}

Journal::Journal(const std::string& path) : path_(path) {
  const auto parent = std::filesystem::path(path).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode))
    throw std::runtime_error(path + ": the journal is not a regular file");
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(path + ": cannot open the journal: " + std::strerror(errno));
  // One writer: a second controller on the same journal would interleave its picks.
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int e = errno;
    ::close(fd_);
    fd_ = -1;
    throw std::runtime_error(path + ": the journal is in use by another process" +
                             (e == EWOULDBLOCK ? std::string(" (another cell-controller on this cell? stop it first)")
                                               : ": " + std::string(std::strerror(e))));
  }
  state_ = readJournal(path);
  c_ = state_.segment;
  // The last line, complete or torn, must not glue onto the next record.
  if (!state_.ends_with_newline) torn_tail_ = true;
}

bool Journal::event(const std::string& name, const std::string& extra) {
  if (!flushPending()) return false;  // records first, in order
  nlohmann::json j = {{"event", name}, {"utc", utcNowText()}};
  std::string line = j.dump();
  if (!extra.empty()) line = line.substr(0, line.size() - 1) + "," + extra + "}";
  if (!writeLine(line + "\n")) {
    ++c_.write_errors;
    return false;
  }
  ++c_.lines;
  return true;
}

bool Journal::openBin(const std::string& bin_id, bool fresh) {
  if (!flushPending()) throw std::runtime_error(path_ + ": cannot write the journal: " + error_);
  if (!fresh && state_.segments > 0 && !state_.bin_finished && state_.bin == bin_id) return true;
  nlohmann::json h = {{"segment", state_.segments + 1}, {"bin", bin_id}, {"utc", utcNowText()}};
  if (!writeLine(h.dump() + "\n")) throw std::runtime_error(path_ + ": cannot write the bin's header: " + error_);
  ++state_.segments;
  state_.bin = bin_id;
  state_.bin_finished = false;
  const uint64_t torn = c_.torn_lines;
  c_ = JournalCounters{};
  c_.torn_lines = torn;
  c_.lines = 1;
  return false;
}

bool Journal::finishBin() {
  if (!event("bin_empty")) return false;
  state_.bin_finished = true;
  return true;
}

bool Journal::markPartOnGripper(const std::string& reason) {
  if (!event("part_on_gripper", "\"reason\":" + nlohmann::json(reason).dump())) return false;
  state_.part_on_gripper = true;
  state_.gripper_reason = reason;
  return true;
}

bool Journal::ackGripper(const std::string& who) {
  if (!event("gripper_cleared", "\"by\":" + nlohmann::json(who).dump())) return false;
  state_.part_on_gripper = false;
  state_.gripper_reason.clear();
  return true;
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
