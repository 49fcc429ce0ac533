#pragma once
// Tool-specific command-line options left over after the common ones (--config, --set,
// --log-level). A bad option is a usage error: message on stderr, exit status 2.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace cell::io {

class ToolArgs {
 public:
  ToolArgs(std::string program, std::vector<std::string> rest, std::string usage)
      : program_(std::move(program)), rest_(std::move(rest)), usage_(std::move(usage)) {
    for (const auto& a : rest_) {
      if (a == "--help" || a == "-h") {
        std::printf("%s\n", usage_.c_str());
        std::exit(0);
      }
    }
  }
  bool flag(const std::string& name) {
    for (std::size_t i = 0; i < rest_.size(); ++i) {
      if (rest_[i] == name) {
        rest_.erase(rest_.begin() + static_cast<long>(i));
        return true;
      }
    }
    return false;
  }
  std::string value(const std::string& name, const std::string& def = "") {
    for (std::size_t i = 0; i < rest_.size(); ++i) {
      if (rest_[i] == name) {
        if (i + 1 >= rest_.size()) die(name + " needs a value");
        std::string v = rest_[i + 1];
        rest_.erase(rest_.begin() + static_cast<long>(i), rest_.begin() + static_cast<long>(i) + 2);
        return v;
      }
    }
    return def;
  }
  long long integer(const std::string& name, long long def) {
    const std::string v = value(name);
    if (v.empty()) return def;
    char* end = nullptr;
    const long long x = std::strtoll(v.c_str(), &end, 10);
    if (!end || *end) die(name + " expects an integer, got '" + v + "'");
    return x;
  }
  double number(const std::string& name, double def) {
    const std::string v = value(name);
    if (v.empty()) return def;
    char* end = nullptr;
    const double x = std::strtod(v.c_str(), &end);
    if (!end || *end) die(name + " expects a number, got '" + v + "'");
    return x;
  }
  /// Arguments that are not options (after the options were read), taken out.
  std::vector<std::string> positional() {
    std::vector<std::string> out;
    for (std::size_t i = 0; i < rest_.size();) {
      if (rest_[i].rfind("--", 0) != 0) {
        out.push_back(rest_[i]);
        rest_.erase(rest_.begin() + static_cast<long>(i));
      } else {
        ++i;
      }
    }
    return out;
  }
  /// Call after reading every option: anything left is an error.
  void finish() {
    if (!rest_.empty()) die("unknown argument '" + rest_.front() + "'");
  }
  [[noreturn]] void die(const std::string& what) const {
    std::fprintf(stderr, "%s: %s\n%s\n", program_.c_str(), what.c_str(), usage_.c_str());
    std::exit(2);
  }

 private:
  std::string program_;
  std::vector<std::string> rest_;
  std::string usage_;
};

}  // namespace cell::io
