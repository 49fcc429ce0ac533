#pragma once
// The pick journal: append-only JSON lines, one per completed pick attempt, written and
// fsync'ed before the next pick starts, so that a crash (even kill -9) loses no completed
// pick. On start the counters resume from the file; a torn last line is ignored.
#include <cstdint>
#include <string>

namespace cell {

struct JournalCounters {
  uint64_t picks = 0;     ///< successful picks
  uint64_t attempts = 0;
  uint64_t failures = 0;
  uint64_t lines = 0;
  uint64_t torn_lines = 0;
};

class Journal {
 public:
  /// Opens (creating directories) and reads the counters. Throws std::runtime_error.
  explicit Journal(const std::string& path);
  ~Journal();
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;
  /// Append one JSON object (no newline inside) and fsync. Throws on I/O errors.
  void append(const std::string& json_line, bool success);
  const JournalCounters& counters() const { return c_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
  JournalCounters c_;
};

}  // namespace cell
