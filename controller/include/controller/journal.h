#pragma once
// The pick journal: append-only JSON lines, one per completed pick attempt, written and
// fsync'ed before the next pick starts, so that a crash (even kill -9) loses no completed
// pick. On start the counters resume from the file: a torn line (cut mid-write, or glued to
// what came after) is skipped with a warning, and a last record without its newline gets one
// before anything is appended. A write that fails keeps the record in memory (pending) until
// flushPending() writes it.
#include <cstdint>
#include <deque>
#include <string>

namespace cell {

struct JournalCounters {
  uint64_t picks = 0;     ///< successful picks
  uint64_t attempts = 0;
  uint64_t failures = 0;
  uint64_t lines = 0;
  uint64_t torn_lines = 0;
  uint64_t write_errors = 0;
};

class Journal {
 public:
  /// Opens (creating directories) and reads the counters. Throws std::runtime_error when the
  /// file cannot be opened or is not a regular file.
  explicit Journal(const std::string& path);
  ~Journal();
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;
  /// Append one JSON object (no newline inside) and fsync. False when the write failed: the
  /// record is kept (pending) and lastError() says why; later records queue behind it.
  bool append(const std::string& json_line, bool success);
  /// Write the pending records, oldest first. True when none is left.
  bool flushPending();
  std::size_t pendingCount() const { return pending_.size(); }
  /// The pending records, one per line (for the log when the run ends with them unwritten).
  std::string pendingText() const;
  const std::string& lastError() const { return error_; }
  const JournalCounters& counters() const { return c_; }
  /// The number the next successful pick gets (written and pending ones counted).
  uint64_t nextPick() const;
  const std::string& path() const { return path_; }
  /// Fault injection for tests: the next n writes fail with EIO (after writing half the line).
  void injectWriteFailures(int n) { inject_failures_ = n; }

 private:
  struct Record {
    std::string line;
    bool success;
  };
  bool writeLine(const std::string& line);
  std::string path_;
  int fd_ = -1;
  JournalCounters c_;
  std::deque<Record> pending_;
  std::string error_;
  bool unsynced_ = false;   ///< the front record is written but its fsync failed
  bool torn_tail_ = false;  ///< a failed write may have left part of a line: end it first
  int inject_failures_ = 0;
};

}  // namespace cell
