#pragma once
// The command line of every bincell program, on CLI11 (kept out of this header: one translation
// unit includes it). The same rules everywhere:
//   --help (exit 0), --version (exit 0); no arguments, an unknown flag, a value that does not
//   parse or is out of range, a missing or empty input file, an output path that cannot be
//   written: one line on stderr naming the problem, exit 2, before any work starts;
//   --config FILE, --set key.path=value (repeatable) and --log-level L where a program reads the
//   cell's configuration.
// runMain() is the guard around a program's body: an exception that would otherwise reach main
// becomes one line on stderr and exit status 1 (2 for a usage or configuration error).
#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace cell {

/// The options common to every program that reads the cell's configuration.
struct CommonArgs {
  std::string config_file;
  std::vector<std::string> overlays;  ///< YAML fragments merged over the config, in order
  std::vector<std::string> overrides;
  std::string log_level;
};

namespace cli {

/// A bad argument or input found after parsing (exit status 2 through runMain).
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// An inclusive range for a numeric option.
struct Bounds {
  double lo;
  double hi;
  bool show_default = true;  ///< false where the default comes from the config (a seed, a count)
};

enum class Need { Optional, Required };

/// The checks made on a path option after parsing.
enum class PathKind {
  Input,      ///< an existing, readable, non-empty regular file
  InputDir,   ///< an existing directory
  Output,     ///< a file that can be created or replaced (its folder exists and is writable)
  OutputDir,  ///< a folder that exists and is writable, or can be created in one that is
  Any,        ///< no check (a socket path, a URL)
};

class Command {
 public:
  Command(std::string program, std::string description);
  ~Command();
  Command(const Command&) = delete;
  Command& operator=(const Command&) = delete;

  /// Adds --config FILE, --overlay FILE (repeatable), --set key.path=value and --log-level L.
  void withConfig(Need config = Need::Optional);
  /// The program may be started without any argument (a daemon); otherwise no arguments is a
  /// usage error.
  void allowNoArguments() { allow_no_args_ = true; }

  void flag(const std::string& name, bool& value, const std::string& help);
  void option(const std::string& name, std::string& value, const std::string& help, Need need = Need::Optional);
  void option(const std::string& name, int& value, const std::string& help, Bounds bounds);
  void option(const std::string& name, long long& value, const std::string& help, Bounds bounds);
  void option(const std::string& name, std::uint64_t& value, const std::string& help, Bounds bounds);
  void option(const std::string& name, double& value, const std::string& help, Bounds bounds);
  /// One of `choices`.
  void choice(const std::string& name, std::string& value, const std::string& help, std::vector<std::string> choices);
  /// A path, checked after parsing as `kind` says.
  void path(const std::string& name, std::string& value, const std::string& help, PathKind kind,
            Need need = Need::Optional);
  /// A positional argument (a path), checked as `kind` says.
  void positional(const std::string& name, std::string& value, const std::string& help, PathKind kind,
                  Need need = Need::Required);
  /// Two options of which at most one may be given.
  void excludes(const std::string& a, const std::string& b);

  /// Parse argv. --help / --version print and exit 0; any problem prints one line and exits 2.
  void parse(int argc, char** argv);
  /// After parse(): was the option given on the command line?
  bool given(const std::string& name) const;
  CommonArgs common() const { return common_; }
  const std::string& program() const { return program_; }
  /// The full help text.
  std::string help() const;

  /// Print "program: what (see program --help)" and exit 2.
  [[noreturn]] void fail(const std::string& what) const;

 private:
  std::string didYouMean(const std::string& arg) const;
  struct Impl;
  struct PathCheck {
    std::string name;
    std::string* value;
    PathKind kind;
  };
  std::string program_;
  std::unique_ptr<Impl> impl_;
  CommonArgs common_;
  std::vector<PathCheck> paths_;
  std::vector<std::string> required_;
  bool allow_no_args_ = false;
  bool with_config_ = false;
};

/// A path's problem for its kind, or "" when fine.
std::string pathProblem(const std::string& path, PathKind kind);

/// A numeric IPv4 address in dotted-quad form (no host names: the cell resolves nothing).
bool isIpv4(const std::string& text);
/// "A.B.C.D:PORT" into its parts; the problem, or "" when fine.
std::string splitAddressPort(const std::string& text, std::string& address, int& port);

/// Levenshtein distance (for "did you mean").
std::size_t editDistance(const std::string& a, const std::string& b);

/// The project's version, as --version prints it.
const char* version();

/// Run `body`; any exception becomes "program: message" on stderr and exit status 1 (2 for a
/// UsageError or an exception whose type is named ConfigError by the caller's catch). Returns
/// the body's status otherwise.
int runMain(const char* program, const std::function<int()>& body);

}  // namespace cli
}  // namespace cell
