#include "controller/config_loader.h"

#include <yaml-cpp/yaml.h>

#include <cstdio>
#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <type_traits>

#include "common/cli.h"
#include "common/logging.h"
#include "controller/config_checks.h"

namespace cell {
namespace {

// Where each --set override or overlay key came from, by key path ("--set k=v" or
// "file:line:column"), so errors name the argument or the overlay's line.
using SetOrigins = std::map<std::string, std::string>;

template <class T>
struct IsStdArray : std::false_type {};
template <class T, std::size_t N>
struct IsStdArray<std::array<T, N>> : std::true_type {};

template <class T>
struct IsStdVector : std::false_type {};
template <class T>
struct IsStdVector<std::vector<T>> : std::true_type {};

std::string fmtNumber(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

class YamlReader {
 public:
  YamlReader(const YAML::Node& node, std::string path, const std::string& file,
             const SetOrigins& sets)
      : node_(node), path_(std::move(path)), file_(file), sets_(sets) {}

  template <class T>
  void operator()(const char* key, T& value) {
    field(key, value, false, nullptr, nullptr);
  }
  template <class T>
  void operator()(const char* key, T& value, double lo, double hi) {
    field(key, value, false, &lo, &hi);
  }
  template <class T>
  void required(const char* key, T& value) {
    field(key, value, true, nullptr, nullptr);
  }
  template <class T>
  void required(const char* key, T& value, double lo, double hi) {
    field(key, value, true, &lo, &hi);
  }
  void choice(const char* key, std::string& value, std::initializer_list<const char*> options) {
    const YAML::Node n = child(key);
    if (!n) return;
    decodeScalar(n, key, value);
    for (const char* o : options)
      if (value == o) return;
    std::string allowed;
    for (const char* o : options) allowed += std::string(allowed.empty() ? "" : ", ") + o;
    fail(n, key, "'" + value + "' is not one of {" + allowed + "}");
  }

  /// An enum spelled as one of its names.
  template <class E>
  void choice(const char* key, E& value, std::initializer_list<std::pair<const char*, E>> options) {
    const YAML::Node n = child(key);
    if (!n) return;
    std::string name;
    decodeScalar(n, key, name);
    for (const auto& [o, e] : options)
      if (name == o) {
        value = e;
        return;
      }
    std::string allowed;
    for (const auto& o : options) allowed += std::string(allowed.empty() ? "" : ", ") + o.first;
    fail(n, key, "'" + name + "' is not one of {" + allowed + "}");
  }

  /// After visiting: every key the schema did not name is an error.
  void finish() const {
    std::set<std::string> keys;
    for (const auto& kv : node_) {
      const std::string k = kv.first.as<std::string>();
      // yaml-cpp keeps both entries of a repeated key; which one a lookup sees is not the
      // integrator's choice, so it is an error.
      if (!keys.insert(k).second) fail(kv.first, k, "duplicate key (it is given twice in this map)");
      if (!seen_.count(k)) fail(kv.first, k, "unknown key" + suggestion(k) + knownKeys());
    }
  }

  template <class S>
  static void decodeStruct(const YAML::Node& node, const std::string& path, const std::string& file,
                           const SetOrigins& sets, S& s) {
    YamlReader r(node, path, file, sets);
    s.visit(r);
    r.finish();
  }

 private:
  std::string keyPath(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

  std::string origin(const YAML::Node& n, const std::string& key) const {
    const std::string kp = keyPath(key);
    for (const auto& [p, arg] : sets_) {
      if (kp == p || kp.rfind(p + ".", 0) == 0 || p.rfind(kp + ".", 0) == 0) return arg;
    }
    const YAML::Mark m = n.Mark();
    if (m.line < 0) return file_;
    return file_ + ":" + std::to_string(m.line + 1) + ":" + std::to_string(m.column + 1);
  }

  [[noreturn]] void fail(const YAML::Node& n, const std::string& key, const std::string& what) const {
    throw ConfigError(origin(n, key) + ": " + keyPath(key) + ": " + what);
  }

  std::string suggestion(const std::string& k) const {
    std::string best;
    std::size_t best_d = std::max<std::size_t>(2, k.size() / 4) + 1;
    for (const auto& d : declared_) {
      const std::size_t e = cli::editDistance(k, d);
      if (e < best_d) {
        best_d = e;
        best = d;
      }
    }
    return best.empty() ? "" : "; did you mean '" + best + "'?";
  }

  std::string knownKeys() const {
    std::string s;
    for (const auto& k : declared_) s += (s.empty() ? " (known keys: " : ", ") + k;
    return s.empty() ? s : s + ")";
  }

  YAML::Node child(const char* key) {
    seen_.insert(key);
    declared_.push_back(key);
    if (!node_ || !node_.IsMap()) return YAML::Node(YAML::NodeType::Undefined);
    // operator[] on a const node does not insert.
    const YAML::Node& cn = node_;
    return cn[key];
  }

  template <class T>
  void field(const char* key, T& value, bool required, const double* lo, const double* hi) {
    const YAML::Node n = child(key);
    if (!n || n.IsNull()) {
      if (required) {
        throw ConfigError(origin(node_, key) + ": " + keyPath(key) + ": missing required key");
      }
      // An absent section still has its required keys: decoded as an empty map, so that a
      // missing camera: section with a real camera says camera.address is missing.
      if constexpr (!std::is_arithmetic_v<T> && !std::is_same_v<T, std::string> && !IsStdArray<T>::value &&
                    !IsStdVector<T>::value)
        decodeStruct(YAML::Node(YAML::NodeType::Map), keyPath(key), file_, sets_, value);
      return;
    }
    decode(n, key, value);
    if (lo && hi) checkRange(n, key, value, *lo, *hi);
  }

  template <class T>
  void checkRange(const YAML::Node& n, const std::string& key, const T& value, double lo,
                  double hi) const {
    if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
      const double v = static_cast<double>(value);
      if (!(v >= lo && v <= hi)) {
        fail(n, key, "value " + fmtNumber(v) + " is out of range [" + fmtNumber(lo) + ", " +
                         fmtNumber(hi) + "]");
      }
    } else if constexpr (IsStdArray<T>::value || IsStdVector<T>::value) {
      if constexpr (std::is_arithmetic_v<typename T::value_type>) {
        for (std::size_t i = 0; i < value.size(); ++i) {
          const double v = static_cast<double>(value[i]);
          if (!(v >= lo && v <= hi)) {
            fail(n, key, "element " + std::to_string(i) + " = " + fmtNumber(v) +
                             " is out of range [" + fmtNumber(lo) + ", " + fmtNumber(hi) + "]");
          }
        }
      }
    }
  }

  template <class T>
  void decodeScalar(const YAML::Node& n, const std::string& key, T& value) const {
    if (!n.IsScalar()) fail(n, key, std::string("expected ") + typeName<T>() + ", got a " +
                                        (n.IsMap() ? "map" : "sequence"));
    try {
      if constexpr (std::is_unsigned_v<T> && !std::is_same_v<T, bool>) {
        if (!n.Scalar().empty() && n.Scalar()[0] == '-') fail(n, key, "expected a non-negative integer");
        const auto v = n.as<unsigned long long>();
        if (v > static_cast<unsigned long long>(std::numeric_limits<T>::max()))
          fail(n, key, "integer " + std::to_string(v) + " does not fit");
        value = static_cast<T>(v);
      } else if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
        const auto v = n.as<long long>();
        if (v < static_cast<long long>(std::numeric_limits<T>::min()) ||
            v > static_cast<long long>(std::numeric_limits<T>::max()))
          fail(n, key, "integer " + std::to_string(v) + " does not fit");
        value = static_cast<T>(v);
      } else {
        value = n.as<T>();
      }
    } catch (const YAML::BadConversion&) {
      fail(n, key, std::string("expected ") + typeName<T>() + ", got '" + n.Scalar() + "'");
    }
  }

  template <class T>
  static const char* typeName() {
    if constexpr (std::is_same_v<T, bool>) return "a boolean (true/false)";
    else if constexpr (std::is_integral_v<T>) return "an integer";
    else if constexpr (std::is_floating_point_v<T>) return "a number";
    else return "a string";
  }

  template <class T>
  void decode(const YAML::Node& n, const std::string& key, T& value) const {
    if constexpr (IsStdArray<T>::value) {
      if (!n.IsSequence() || n.size() != value.size())
        fail(n, key, "expected a sequence of " + std::to_string(value.size()) + " numbers");
      for (std::size_t i = 0; i < value.size(); ++i) decodeScalar(n[i], key, value[i]);
    } else if constexpr (IsStdVector<T>::value) {
      if (!n.IsSequence()) fail(n, key, "expected a sequence");
      value.clear();
      for (std::size_t i = 0; i < n.size(); ++i) {
        typename T::value_type e{};
        if constexpr (std::is_arithmetic_v<typename T::value_type> ||
                      std::is_same_v<typename T::value_type, std::string>) {
          decodeScalar(n[i], key, e);
        } else {
          decodeStruct(n[i], keyPath(key) + "[" + std::to_string(i) + "]", file_, sets_, e);
        }
        value.push_back(e);
      }
    } else if constexpr (std::is_arithmetic_v<T> || std::is_same_v<T, std::string>) {
      decodeScalar(n, key, value);
    } else {
      if (!n.IsMap()) fail(n, key, "expected a map");
      decodeStruct(n, keyPath(key), file_, sets_, value);
    }
  }

  YAML::Node node_;
  std::string path_;
  const std::string& file_;
  const SetOrigins& sets_;
  std::set<std::string> seen_;
  std::vector<std::string> declared_;
};

/// The schema's other direction: a config struct as a YAML node (every key, enums by name).
class YamlWriter {
 public:
  explicit YamlWriter(YAML::Node& node) : node_(node) {}
  template <class T>
  void operator()(const char* key, T& value) {
    node_[key] = encode(value);
  }
  template <class T>
  void operator()(const char* key, T& value, double, double) {
    node_[key] = encode(value);
  }
  template <class T>
  void required(const char* key, T& value) {
    node_[key] = encode(value);
  }
  template <class T>
  void required(const char* key, T& value, double, double) {
    node_[key] = encode(value);
  }
  void choice(const char* key, std::string& value, std::initializer_list<const char*>) { node_[key] = value; }
  template <class E>
  void choice(const char* key, E& value, std::initializer_list<std::pair<const char*, E>> options) {
    for (const auto& [name, e] : options)
      if (e == value) node_[key] = std::string(name);
  }

  template <class T>
  static YAML::Node encode(T& value) {
    if constexpr (std::is_arithmetic_v<T> || std::is_same_v<T, std::string>) {
      return YAML::Node(value);
    } else if constexpr (IsStdArray<T>::value || IsStdVector<T>::value) {
      YAML::Node seq(YAML::NodeType::Sequence);
      for (auto& e : value) seq.push_back(encode(e));
      if constexpr (std::is_arithmetic_v<typename T::value_type>) seq.SetStyle(YAML::EmitterStyle::Flow);
      return seq;
    } else {
      YAML::Node map(YAML::NodeType::Map);
      YamlWriter w(map);
      value.visit(w);
      return map;
    }
  }

 private:
  YAML::Node& node_;
};

void applyOverride(YAML::Node& root, const std::string& arg, SetOrigins& origins) {
  const auto eq = arg.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw ConfigError("--set " + arg + ": expected key.path=value");
  }
  const std::string path = arg.substr(0, eq);
  const std::string text = arg.substr(eq + 1);
  YAML::Node value;
  try {
    value = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw ConfigError("--set " + arg + ": value is not valid YAML: " + e.msg);
  }
  // Walk (and create) maps along the path; yaml-cpp nodes are handles, so reassignment rebinds.
  std::vector<std::string> parts;
  std::stringstream ss(path);
  for (std::string p; std::getline(ss, p, '.');) {
    if (p.empty()) throw ConfigError("--set " + arg + ": empty component in key path");
    parts.push_back(p);
  }
  std::vector<YAML::Node> chain{root};
  for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
    YAML::Node next = chain.back()[parts[i]];
    if (next && !next.IsMap() && !next.IsNull()) {
      throw ConfigError("--set " + arg + ": '" + parts[i] + "' is not a map");
    }
    chain.push_back(next);
  }
  chain.back()[parts.back()] = value;
  origins[path] = "--set " + arg;
}

/// Merge `overlay`'s leaves over `root` (maps merged key by key; a scalar or a sequence
/// replaces), remembering where each came from.
void mergeOverlay(YAML::Node root, const YAML::Node& overlay, const std::string& path, const std::string& file,
                  SetOrigins& origins) {
  std::set<std::string> keys;
  for (const auto& kv : overlay) {
    const std::string k = kv.first.as<std::string>();
    const std::string kp = path.empty() ? k : path + "." + k;
    const YAML::Mark m = kv.first.Mark();
    const std::string where = file + ":" + std::to_string(m.line + 1) + ":" + std::to_string(m.column + 1);
    if (!keys.insert(k).second) throw ConfigError(where + ": " + kp + ": duplicate key (it is given twice in this map)");
    YAML::Node target = root[k];
    if (kv.second.IsMap() && (target.IsMap() || !target)) {
      if (!target) root[k] = YAML::Node(YAML::NodeType::Map);
      mergeOverlay(root[k], kv.second, kp, file, origins);
    } else {
      root[k] = kv.second;
      origins[kp] = where;
    }
  }
}

YAML::Node parseYaml(const std::string& name, const std::string& text) {
  try {
    return YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw ConfigError(name + ":" + std::to_string(e.mark.line + 1) + ":" + std::to_string(e.mark.column + 1) +
                      ": YAML syntax error: " + e.msg);
  }
}

std::string readFile(const std::string& file) {
  if (const std::string why = cli::pathProblem(file, cli::PathKind::Input); !why.empty())
    throw ConfigError(why + " (the config must be a YAML file)");
  std::ifstream in(file);
  if (!in) throw ConfigError(file + ": cannot open the config file");
  std::stringstream s;
  s << in.rdbuf();
  if (!in.good() && !in.eof()) throw ConfigError(file + ": read error");
  return s.str();
}

}  // namespace

CellConfig loadConfig(const std::string& file, const std::vector<std::string>& overrides,
                      const std::vector<std::string>& overlays) {
  const std::string name = file.empty() ? std::string("<embedded config/sim.yaml>") : file;
  const std::string text = file.empty() ? std::string(embeddedSimYaml()) : readFile(file);
  YAML::Node root = parseYaml(name, text);
  if (root.IsNull() && !file.empty())
    throw ConfigError(name + ": no configuration in it (empty, or only comments); start from config/cell.yaml or config/sim.yaml");
  if (root.IsNull()) root = YAML::Node(YAML::NodeType::Map);
  if (!root.IsMap()) throw ConfigError(name + ": the top level must be a map of sections (logging, camera, rsi, ...)");
  SetOrigins origins;
  for (const auto& f : overlays) {
    const YAML::Node o = parseYaml(f, readFile(f));
    if (!o.IsMap()) throw ConfigError(f + ": an overlay is a map of sections, like the config it is merged into");
    mergeOverlay(root, o, "", f, origins);
  }
  for (const auto& o : overrides) applyOverride(root, o, origins);
  CellConfig cfg;
  YamlReader::decodeStruct(root, "", name, origins, cfg);
  try {
    cfg.validate();
    checkPlausible(cfg);
  } catch (const ConfigError& e) {
    throw ConfigError(name + ": " + e.what());
  }
  return cfg;
}

std::string dumpConfig(const CellConfig& cfg) {
  CellConfig copy = cfg;  // visit() takes its fields by reference
  YAML::Emitter out;
  out.SetDoublePrecision(12);
  out << YamlWriter::encode(copy);
  return std::string(out.c_str()) + "\n";
}

CellConfig loadConfigOrExit(const CommonArgs& args, const std::string& program) {
  try {
    std::vector<std::string> ov = args.overrides;
    if (!args.log_level.empty()) ov.push_back("logging.level=" + args.log_level);
    CellConfig cfg = loadConfig(args.config_file, ov, args.overlays);
    setupLogging(cfg.logging, program);
    return cfg;
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "%s: configuration error: %s\n", program.c_str(), e.what());
    std::exit(2);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: %s\n", program.c_str(), e.what());
    std::exit(2);
  }
}

}  // namespace cell
