#pragma once
// The pick journal: append-only JSON lines, one per completed pick attempt, written and
// fsync'ed before the next pick starts, so that a crash (even kill -9) loses no completed
// pick. On start the counters resume from the file: a torn line (cut mid-write, or glued to
// what came after) is skipped with a warning, and a last record without its newline gets one
// before anything is appended. A write that fails keeps the record in memory (pending) until
// flushPending() writes it.
//
// Bins: the journal is a list of segments, one per bin, each opened by a header line
// {"segment": N, "bin": ID, ...}; a finished bin ends with {"event": "bin_empty"}. The counters
// (and the pick numbers) are the current segment's. openBin() decides: the same bin, not
// finished, and not declared fresh -> resume its segment; otherwise a new one. Event lines
// ("event": part_on_gripper / gripper_cleared / bin_empty / new_bin) are not pick attempts.
// One process at a time: the file is locked (flock) while open; a second one is refused.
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

/// What a journal file says, read without opening it for writing (no lock).
struct JournalState {
  JournalCounters segment;        ///< the last segment's counters
  uint64_t segments = 0;          ///< headers seen
  uint64_t records = 0;           ///< pick records in the whole file
  std::string bin;                ///< the last segment's bin id ("" before any header)
  bool bin_finished = false;      ///< the last segment ended with bin_empty
  bool part_on_gripper = false;   ///< a part_on_gripper event not followed by gripper_cleared
  std::string gripper_reason;     ///< why the part is thought to be on the gripper
  bool ends_with_newline = true;
};
JournalState readJournal(const std::string& path);

class Journal {
 public:
  /// Opens (creating directories) and reads the counters. Throws std::runtime_error when the
  /// file cannot be opened or is not a regular file.
  explicit Journal(const std::string& path);
  /// Begin or resume the bin `bin_id` (see above). True when it resumed; the counters are the
  /// segment's either way. `fresh`: this bin is new whatever the journal says (the simulated
  /// cell's bins; cellctl new-bin).
  bool openBin(const std::string& bin_id, bool fresh);
  /// The bin is empty: the next openBin starts a new segment.
  bool finishBin();
  /// A link loss (or a stop) with the vacuum on: the part may be on the cup. Written at once;
  /// the next start waits for ackGripper().
  bool markPartOnGripper(const std::string& reason);
  bool ackGripper(const std::string& who);
  bool partOnGripper() const { return state_.part_on_gripper; }
  const std::string& gripperReason() const { return state_.gripper_reason; }
  const JournalState& state() const { return state_; }
  /// Appends one event line {"event": name, ...extra}; false when the write failed.
  bool event(const std::string& name, const std::string& extra_json_fields = "");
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
  JournalState state_;
  std::deque<Record> pending_;
  std::string error_;
  bool unsynced_ = false;   ///< the front record is written but its fsync failed
  bool torn_tail_ = false;  ///< a failed write may have left part of a line: end it first
  int inject_failures_ = 0;
};

}  // namespace cell
