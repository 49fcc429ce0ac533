#include "common/cli.h"

#include <sys/stat.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <algorithm>
#include <set>
#include <type_traits>

#include "common/config_types.h"

#ifndef BINCELL_VERSION
#define BINCELL_VERSION "unknown"
#endif

namespace cell::cli {

struct Command::Impl {
  CLI::App app;
  std::set<std::string> names;
  Impl(const std::string& description, const std::string& program) : app(description, program) {}
  CLI::Option* find(const std::string& name) { return app.get_option_no_throw(name); }
};

namespace {

std::string fmt(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

/// Strict numbers: the whole text is the number (no "5x", no "1.5" for an integer), in range.
template <class T>
void addNumber(CLI::App& app, const std::string& name, T& value, const std::string& help, Bounds b) {
  constexpr bool integer = std::is_integral_v<T>;
  auto check = [b](std::string& text) -> std::string {
    errno = 0;
    char* end = nullptr;
    const char* c = text.c_str();
    double v = 0;
    if (integer) {
      const long long x = std::strtoll(c, &end, 10);
      v = static_cast<double>(x);
    } else {
      v = std::strtod(c, &end);
    }
    if (text.empty() || end == c || *end != 0 || errno == ERANGE || !std::isfinite(v))
      return "'" + text + "' is not " + (integer ? "an integer" : "a number");
    if (v < b.lo || v > b.hi) return "'" + text + "' is out of range [" + fmt(b.lo) + ", " + fmt(b.hi) + "]";
    return "";
  };
  const std::string range = b.hi >= 1e15 ? " >= " + fmt(b.lo) : " in [" + fmt(b.lo) + ", " + fmt(b.hi) + "]";
  auto* o = app.add_option(name, value, help)->type_name(std::string(integer ? "INT" : "NUMBER") + range)->check(CLI::Validator(check, ""));
  if (b.show_default) o->capture_default_str();
}

bool writableDir(const std::string& dir) { return ::access(dir.c_str(), W_OK | X_OK) == 0; }

}  // namespace

const char* version() { return BINCELL_VERSION; }

std::size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

bool isIpv4(const std::string& text) {
  int parts = 0;
  std::size_t i = 0;
  while (i <= text.size()) {
    std::size_t j = i;
    int value = 0;
    while (j < text.size() && text[j] >= '0' && text[j] <= '9' && j - i < 3) value = value * 10 + (text[j++] - '0');
    if (j == i || value > 255 || (j - i > 1 && text[i] == '0')) return false;
    ++parts;
    if (j == text.size()) break;
    if (text[j] != '.') return false;
    i = j + 1;
  }
  return parts == 4;
}

std::string splitAddressPort(const std::string& text, std::string& address, int& port) {
  const auto colon = text.rfind(':');
  if (colon == std::string::npos) return "'" + text + "' is not ADDRESS:PORT";
  const std::string a = text.substr(0, colon), p = text.substr(colon + 1);
  if (!isIpv4(a)) return "'" + a + "' is not a numeric IPv4 address";
  if (p.empty() || p.size() > 5 || p.find_first_not_of("0123456789") != std::string::npos || std::stoi(p) < 1 || std::stoi(p) > 65535)
    return "'" + p + "' is not a port (1-65535)";
  address = a;
  port = std::stoi(p);
  return "";
}

std::string pathProblem(const std::string& path, PathKind kind) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (kind == PathKind::Any) return "";
  if (path.empty()) return "an empty path";
  switch (kind) {
    case PathKind::Input: {
      struct stat st {};
      if (::stat(path.c_str(), &st) != 0) return path + ": no such file";
      if (S_ISDIR(st.st_mode)) return path + ": is a directory, not a file";
      if (!S_ISREG(st.st_mode)) return path + ": not a regular file";
      if (::access(path.c_str(), R_OK) != 0) return path + ": not readable";
      if (st.st_size == 0) return path + ": the file is empty";
      return "";
    }
    case PathKind::InputDir:
      if (!fs::exists(path, ec)) return path + ": no such directory";
      if (!fs::is_directory(path, ec)) return path + ": not a directory";
      return "";
    case PathKind::Output: {
      if (fs::is_directory(path, ec)) return path + ": is a directory";
      fs::path parent = fs::path(path).parent_path();
      if (parent.empty()) parent = ".";
      if (!fs::is_directory(parent, ec)) return path + ": the folder " + parent.string() + " does not exist";
      if (fs::exists(path, ec) ? ::access(path.c_str(), W_OK) != 0 : !writableDir(parent.string()))
        return path + ": not writable";
      return "";
    }
    case PathKind::OutputDir: {
      if (fs::exists(path, ec)) {
        if (!fs::is_directory(path, ec)) return path + ": exists and is not a directory";
        return writableDir(path) ? "" : path + ": the directory is not writable";
      }
      // The nearest existing ancestor must be a writable directory (the rest is created).
      fs::path p = fs::absolute(path, ec).parent_path();
      while (!p.empty() && !fs::exists(p, ec)) p = p.parent_path();
      if (p.empty() || !fs::is_directory(p, ec)) return path + ": cannot be created";
      return writableDir(p.string()) ? "" : path + ": cannot be created in " + p.string() + " (not writable)";
    }
    case PathKind::Any:
      break;
  }
  return "";
}

Command::Command(std::string program, std::string description)
    : program_(std::move(program)), impl_(std::make_unique<Impl>(std::move(description), program_)) {
  impl_->app.set_version_flag("--version", program_ + " (bincell) " + version(), "print the version and exit");
  impl_->app.set_help_flag("-h,--help", "print this help and exit");
  impl_->app.option_defaults()->always_capture_default(false);
  impl_->app.allow_extras(true);  // reported by parse() after the parse, with a suggestion
}

Command::~Command() = default;

void Command::withConfig(Need config) {
  with_config_ = true;
  path("--config", common_.config_file, "the cell's configuration (YAML), e.g. config/sim.yaml", PathKind::Input, config);
  impl_->app.add_option("--overlay", common_.overlays, "merge this YAML fragment over the config (repeatable), e.g. fit-uncertainty's output")
      ->allow_extra_args(false)
      ->type_name("FILE");
  impl_->app.add_option("--set", common_.overrides, "override one configuration key (repeatable), key.path=value")
      ->allow_extra_args(false)
      ->type_name("KEY=VALUE");
  choice("--log-level", common_.log_level, "log level", {"trace", "debug", "info", "warn", "error", "critical", "off"});
}

void Command::flag(const std::string& name, bool& value, const std::string& help) {
  impl_->app.add_flag(name, value, help);
}

void Command::option(const std::string& name, std::string& value, const std::string& help, Need need) {
  impl_->app.add_option(name, value, help);
  if (need == Need::Required) required_.push_back(name);
}

void Command::option(const std::string& name, int& value, const std::string& help, Bounds bounds) {
  addNumber(impl_->app, name, value, help, bounds);
}
void Command::option(const std::string& name, long long& value, const std::string& help, Bounds bounds) {
  addNumber(impl_->app, name, value, help, bounds);
}
void Command::option(const std::string& name, std::uint64_t& value, const std::string& help, Bounds bounds) {
  addNumber(impl_->app, name, value, help, bounds);
}
void Command::option(const std::string& name, double& value, const std::string& help, Bounds bounds) {
  addNumber(impl_->app, name, value, help, bounds);
}

void Command::choice(const std::string& name, std::string& value, const std::string& help,
                     std::vector<std::string> choices) {
  impl_->app.add_option(name, value, help)->check(CLI::IsMember(std::move(choices)));
}

void Command::path(const std::string& name, std::string& value, const std::string& help, PathKind kind, Need need) {
  auto* o = impl_->app.add_option(name, value, help);
  o->type_name(kind == PathKind::InputDir || kind == PathKind::OutputDir ? "DIR" : "FILE");
  if (need == Need::Required) {
    required_.push_back(name);
    o->description(help + " (required)");
  }
  paths_.push_back({name, &value, kind});
}

void Command::positional(const std::string& name, std::string& value, const std::string& help, PathKind kind,
                         Need need) {
  impl_->app.add_option(name, value, help);
  if (need == Need::Required) required_.push_back(name);
  paths_.push_back({name, &value, kind});
}

void Command::excludes(const std::string& a, const std::string& b) {
  CLI::Option* oa = impl_->find(a);
  CLI::Option* ob = impl_->find(b);
  if (oa && ob) oa->excludes(ob);
}

std::string Command::didYouMean(const std::string& arg) const {
  const std::string key = arg.substr(0, arg.find('='));
  std::string best;
  std::size_t best_d = 3;  // suggest only close names
  for (const CLI::Option* o : impl_->app.get_options()) {
    for (const std::string& n : o->get_lnames()) {
      const std::size_t d = editDistance(key, "--" + n);
      if (d < best_d) {
        best_d = d;
        best = "--" + n;
      }
    }
  }
  return best.empty() ? "" : "; did you mean " + best + "?";
}

std::string Command::help() const { return impl_->app.help(); }

void Command::fail(const std::string& what) const {
  std::fprintf(stderr, "%s: %s (see %s --help)\n", program_.c_str(), what.c_str(), program_.c_str());
  std::exit(2);
}

void Command::parse(int argc, char** argv) {
  if (argc <= 1 && !allow_no_args_) fail("no arguments given");
  try {
    impl_->app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::fputs(impl_->app.help().c_str(), stdout);
    std::exit(0);
  } catch (const CLI::CallForAllHelp&) {
    std::fputs(impl_->app.help("", CLI::AppFormatMode::All).c_str(), stdout);
    std::exit(0);
  } catch (const CLI::CallForVersion& e) {
    std::printf("%s\n", e.what());
    std::exit(0);
  } catch (const CLI::ParseError& e) {
    std::string what = e.what();
    for (char& c : what)
      if (c == '\n') c = ' ';
    fail(what);
  }
  const std::vector<std::string> extra = impl_->app.remaining();
  if (!extra.empty()) {
    const std::string& a = extra.front();
    if (a.rfind("-", 0) != 0) fail("unexpected argument '" + a + "'");
    fail("unknown option '" + a + "'" + didYouMean(a));
  }
  for (const auto& p : paths_) {
    if (!given(p.name)) continue;
    if (const std::string why = pathProblem(*p.value, p.kind); !why.empty()) fail(p.name + ": " + why);
  }
  for (const auto& f : common_.overlays)
    if (const std::string why = pathProblem(f, PathKind::Input); !why.empty()) fail("--overlay: " + why);
  for (const auto& r : required_)
    if (!given(r)) fail(r + " is required");
}

bool Command::given(const std::string& name) const {
  const CLI::Option* o = impl_->app.get_option_no_throw(name);
  return o && o->count() > 0;
}

int runMain(const char* program, const std::function<int()>& body) {
  try {
    return body();
  } catch (const UsageError& e) {
    std::fprintf(stderr, "%s: %s\n", program, e.what());
    return 2;
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "%s: configuration error: %s\n", program, e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", program, e.what());
    return 1;
  } catch (...) {
    std::fprintf(stderr, "%s: error: unknown exception\n", program);
    return 1;
  }
}

}  // namespace cell::cli
