#include "cloud_io.h"

#include <pcl/PCLPointCloud2.h>
#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <stdexcept>
#include <system_error>
#include <vector>

namespace cell::io {
namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw std::runtime_error(path + ": " + what);
}

// PCL reports why a file was refused only on stderr. While one of its readers runs, stderr
// goes to a temporary file, so the reason can be given in our own error (and is not printed
// over the tool's output). Single-threaded use only: the tools read their files up front.
class StderrCapture {
 public:
  StderrCapture() {
    std::fflush(stderr);
    file_ = std::tmpfile();
    saved_ = ::dup(STDERR_FILENO);
    if (file_ && saved_ >= 0) ::dup2(::fileno(file_), STDERR_FILENO);
  }
  ~StderrCapture() { restore(); }
  StderrCapture(const StderrCapture&) = delete;
  StderrCapture& operator=(const StderrCapture&) = delete;

  /// What was written while capturing, as one line without PCL's colour codes and prefixes.
  std::string finish() {
    restore();
    std::string text;
    if (file_) {
      std::rewind(file_);
      char buf[512];
      while (std::size_t n = std::fread(buf, 1, sizeof buf, file_)) text.append(buf, n);
      std::fclose(file_);
      file_ = nullptr;
    }
    std::string clean;
    for (std::size_t i = 0; i < text.size(); ++i) {
      if (text[i] == '\x1b') {  // ESC [ ... m
        while (i < text.size() && text[i] != 'm') ++i;
        continue;
      }
      clean += text[i] == '\n' ? ' ' : text[i];
    }
    // "[pcl::PCDReader::read] " and the like say which reader, not why.
    for (std::size_t b; (b = clean.find("[pcl::")) != std::string::npos;) {
      const std::size_t e = clean.find("] ", b);
      if (e == std::string::npos) break;
      clean.erase(b, e + 2 - b);
    }
    while (!clean.empty() && std::isspace(static_cast<unsigned char>(clean.back()))) clean.pop_back();
    while (!clean.empty() && std::isspace(static_cast<unsigned char>(clean.front()))) clean.erase(0, 1);
    return clean;
  }

 private:
  void restore() {
    if (saved_ >= 0) {
      std::fflush(stderr);
      ::dup2(saved_, STDERR_FILENO);
      ::close(saved_);
      saved_ = -1;
    }
  }
  std::FILE* file_ = nullptr;
  int saved_ = -1;
};

// PCL's PCD reader trusts its header: a file without one crashes it, and a header claiming
// more points than the file can hold makes it allocate that much before it notices. So the
// header is looked at first: the lines PCL needs are there, the numbers are whole and
// positive, and the claimed data can fit in the file (binary_compressed data expands at
// most about 100-fold).
void checkPcdHeader(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) fail(path, std::string("cannot open: ") + std::strerror(errno));
  std::string head(65536, '\0');
  head.resize(std::fread(head.data(), 1, head.size(), f));
  std::fclose(f);
  std::error_code ec;
  const auto file_bytes = static_cast<double>(std::filesystem::file_size(path, ec));
  long long width = -1, height = 1, points = -1, fields = 0, point_bytes = 0, point_values = 0;
  std::vector<long long> sizes, counts;
  std::string data;
  std::size_t pos = 0;
  auto whole = [&](const std::string& key, const std::string& tok) {
    char* end = nullptr;
    errno = 0;
    const long long v = std::strtoll(tok.c_str(), &end, 10);
    if (tok.empty() || *end || errno || v < 0) fail(path, "PCD header: " + key + " '" + tok + "' is not a whole number");
    return v;
  };
  while (pos < head.size() && data.empty()) {
    std::size_t eol = head.find('\n', pos);
    if (eol == std::string::npos) eol = head.size();
    std::string line = head.substr(pos, eol - pos);
    pos = eol + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> tok;
    for (std::size_t b = 0; b < line.size();) {
      while (b < line.size() && std::isspace(static_cast<unsigned char>(line[b]))) ++b;
      std::size_t e = b;
      while (e < line.size() && !std::isspace(static_cast<unsigned char>(line[e]))) ++e;
      if (e > b) tok.push_back(line.substr(b, e - b));
      b = e;
    }
    if (tok.empty()) continue;
    const std::string& key = tok[0];
    auto one = [&]() -> const std::string& {
      if (tok.size() != 2) fail(path, "PCD header: " + key + " needs one value");
      return tok[1];
    };
    if (key == "FIELDS" || key == "COLUMNS") fields = static_cast<long long>(tok.size()) - 1;
    else if (key == "SIZE") for (std::size_t i = 1; i < tok.size(); ++i) sizes.push_back(whole(key, tok[i]));
    else if (key == "COUNT") for (std::size_t i = 1; i < tok.size(); ++i) counts.push_back(whole(key, tok[i]));
    else if (key == "WIDTH") width = whole(key, one());
    else if (key == "HEIGHT") height = whole(key, one());
    else if (key == "POINTS") points = whole(key, one());
    else if (key == "DATA") data = one();
    // PCL stops reading its header at a line it does not know and returns an empty cloud with
    // success: such a file is refused here by name instead.
    else if (key != "VERSION" && key != "TYPE" && key != "VIEWPOINT") fail(path, "PCD header: unknown line '" + key + "'");
  }
  if (data.empty()) fail(path, "not a PCD file (no DATA line in its header)");
  if (data != "ascii" && data != "binary" && data != "binary_compressed")
    fail(path, "PCD header: unknown DATA '" + data + "' (ascii, binary or binary_compressed)");
  if (fields == 0) fail(path, "PCD header: no FIELDS");
  if (static_cast<long long>(sizes.size()) != fields) fail(path, "PCD header: SIZE does not give one size per field");
  if (!counts.empty() && static_cast<long long>(counts.size()) != fields)
    fail(path, "PCD header: COUNT does not give one count per field");
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    if (sizes[i] != 1 && sizes[i] != 2 && sizes[i] != 4 && sizes[i] != 8) fail(path, "PCD header: SIZE must be 1, 2, 4 or 8");
    const long long c = counts.empty() ? 1 : counts[i];
    if (c < 1 || c > 1'000'000) fail(path, "PCD header: COUNT must be between 1 and 1000000");
    point_bytes += sizes[i] * c;
    point_values += c;
  }
  if (width <= 0 || height <= 0) fail(path, "PCD header: WIDTH and HEIGHT must be positive");
  if (width > 100'000'000 || height > 100'000'000 || width * height > 500'000'000)
    fail(path, "PCD header: more points than any scan has (" + std::to_string(width) + " x " + std::to_string(height) + ")");
  if (points >= 0 && points != width * height) fail(path, "PCD header: POINTS is not WIDTH x HEIGHT");
  // ascii: at least a digit and a separator per value.
  const double claimed = static_cast<double>(width * height) *
                         static_cast<double>(data == "ascii" ? 2 * point_values : point_bytes);
  const double room = std::max(0.0, file_bytes - static_cast<double>(pos));
  const double expand = data == "binary_compressed" ? 100.0 : 1.0;
  if (claimed > room * expand + 64) fail(path, "data is shorter than the header says (truncated)");
}

// A file the readers may be given: it exists, is a regular file, is not empty, can be opened.
void checkReadable(const std::string& path) {
  std::error_code ec;
  const auto st = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(st)) fail(path, "no such file");
  if (std::filesystem::is_directory(st)) fail(path, "is a directory, not a cloud file");
  if (!std::filesystem::is_regular_file(st)) fail(path, "is not a regular file");
  if (std::filesystem::file_size(path, ec) == 0) fail(path, "is empty");
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) fail(path, std::string("cannot open: ") + std::strerror(errno));
  std::fclose(f);
}

std::string lowerExtension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

const pcl::PCLPointField* field(const pcl::PCLPointCloud2& blob, const char* name) {
  for (const auto& f : blob.fields)
    if (f.name == name) return &f;
  return nullptr;
}

int fieldSize(uint8_t datatype) {
  switch (datatype) {
    case pcl::PCLPointField::INT8:
    case pcl::PCLPointField::UINT8: return 1;
    case pcl::PCLPointField::INT16:
    case pcl::PCLPointField::UINT16: return 2;
    case pcl::PCLPointField::INT32:
    case pcl::PCLPointField::UINT32:
    case pcl::PCLPointField::FLOAT32: return 4;
    case pcl::PCLPointField::FLOAT64: return 8;
    default: return 0;
  }
}

// One value of a field, of whatever type the file stores it in.
double scalarAt(const uint8_t* p, uint8_t datatype) {
  switch (datatype) {
    case pcl::PCLPointField::INT8: return static_cast<int8_t>(*p);
    case pcl::PCLPointField::UINT8: return *p;
    case pcl::PCLPointField::INT16: { int16_t v; std::memcpy(&v, p, 2); return v; }
    case pcl::PCLPointField::UINT16: { uint16_t v; std::memcpy(&v, p, 2); return v; }
    case pcl::PCLPointField::INT32: { int32_t v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::UINT32: { uint32_t v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::FLOAT32: { float v; std::memcpy(&v, p, 4); return v; }
    case pcl::PCLPointField::FLOAT64: { double v; std::memcpy(&v, p, 8); return v; }
    default: return std::numeric_limits<double>::quiet_NaN();
  }
}

perception::OrganizedCloud fromBlob(const std::string& path, const pcl::PCLPointCloud2& blob) {
  const pcl::PCLPointField* fx = field(blob, "x");
  const pcl::PCLPointField* fy = field(blob, "y");
  const pcl::PCLPointField* fz = field(blob, "z");
  if (!fx || !fy || !fz) fail(path, "has no x y z fields");
  if (blob.is_bigendian) fail(path, "big-endian data is not supported");
  const pcl::PCLPointField* fi = field(blob, "intensity");
  for (const pcl::PCLPointField* f : {fx, fy, fz, fi}) {
    if (!f) continue;
    if (fieldSize(f->datatype) == 0) fail(path, "field " + f->name + " has an unknown type");
    if (f->offset + static_cast<std::size_t>(fieldSize(f->datatype)) > blob.point_step)
      fail(path, "field " + f->name + " lies outside the point");
  }
  const std::size_t w = blob.width, h = blob.height;
  if (w == 0 || h == 0) fail(path, "has no points");
  if (w * h > static_cast<std::size_t>(std::numeric_limits<int>::max())) fail(path, "has too many points");
  if (blob.row_step < w * blob.point_step || blob.data.size() < h * blob.row_step)
    fail(path, "data is shorter than the header says (truncated)");
  perception::OrganizedCloud c;
  c.resize(static_cast<int>(h), static_cast<int>(w));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t r = 0; r < h; ++r) {
    for (std::size_t col = 0; col < w; ++col) {
      const uint8_t* p = blob.data.data() + r * blob.row_step + col * blob.point_step;
      const std::size_t i = r * w + col;
      const double x = scalarAt(p + fx->offset, fx->datatype);
      const double y = scalarAt(p + fy->offset, fy->datatype);
      const double z = scalarAt(p + fz->offset, fz->datatype);
      if (std::isfinite(x) && std::isfinite(y) && std::isfinite(z)) {
        c.xyz[i] = Eigen::Vector3d(x, y, z).cast<float>();
      } else {
        c.xyz[i] = Eigen::Vector3f::Constant(nan);
      }
      if (fi) {
        const double v = scalarAt(p + fi->offset, fi->datatype);
        c.intensity[i] = std::isfinite(v) ? static_cast<uint16_t>(std::clamp(v, 0.0, 65535.0)) : 0;
      }
    }
  }
  return c;
}

// Runs a PCL reader or writer with its messages captured; a negative result or an exception is
// an error whose reason is PCL's message (or `fallback` when it said nothing).
void runPcl(const std::string& path, const std::string& fallback, const std::function<int()>& op) {
  int rc = -1;
  std::string thrown;
  StderrCapture capture;
  try {
    rc = op();
  } catch (const std::exception& e) {
    thrown = e.what();
  }
  const std::string said = capture.finish();
  if (rc >= 0 && thrown.empty()) return;
  std::string why = !thrown.empty() ? thrown : said;
  fail(path, why.empty() ? fallback : fallback + " (" + why + ")");
}

void checkWritten(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec) || std::filesystem::file_size(path, ec) == 0 || ec)
    fail(path, "was not written");
}

}  // namespace

const char* toString(PcdEncoding e) {
  switch (e) {
    case PcdEncoding::Ascii: return "ascii";
    case PcdEncoding::Binary: return "binary";
    case PcdEncoding::BinaryCompressed: return "binary_compressed";
  }
  return "?";
}

PcdEncoding pcdEncodingFromString(const std::string& s) {
  for (PcdEncoding e : {PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed})
    if (s == toString(e)) return e;
  throw std::invalid_argument("unknown PCD encoding '" + s + "' (ascii, binary or binary_compressed)");
}

void writePcd(const std::string& path, const perception::OrganizedCloud& cloud, PcdEncoding encoding) {
  pcl::PCLPointCloud2 blob;
  blob.width = static_cast<uint32_t>(cloud.cols);
  blob.height = static_cast<uint32_t>(cloud.rows);
  blob.is_dense = false;
  blob.point_step = 14;
  blob.row_step = blob.point_step * blob.width;
  for (const auto& [name, offset, type] : {std::tuple{"x", 0u, pcl::PCLPointField::FLOAT32},
                                           std::tuple{"y", 4u, pcl::PCLPointField::FLOAT32},
                                           std::tuple{"z", 8u, pcl::PCLPointField::FLOAT32},
                                           std::tuple{"intensity", 12u, pcl::PCLPointField::UINT16}}) {
    pcl::PCLPointField f;
    f.name = name;
    f.offset = offset;
    f.datatype = type;
    f.count = 1;
    blob.fields.push_back(f);
  }
  blob.data.resize(cloud.xyz.size() * blob.point_step);
  for (std::size_t i = 0; i < cloud.xyz.size(); ++i) {
    std::memcpy(&blob.data[i * 14], cloud.xyz[i].data(), 12);
    std::memcpy(&blob.data[i * 14 + 12], &cloud.intensity[i], 2);
  }
  pcl::PCDWriter writer;
  runPcl(path, "cannot write the PCD file", [&] {
    switch (encoding) {
      case PcdEncoding::Ascii: return writer.writeASCII(path, blob);
      case PcdEncoding::Binary: return writer.writeBinary(path, blob);
      case PcdEncoding::BinaryCompressed: return writer.writeBinaryCompressed(path, blob);
    }
    return -1;
  });
  checkWritten(path);
}

perception::OrganizedCloud readCloud(const std::string& path) {
  const std::string ext = lowerExtension(path);
  if (ext != ".pcd" && ext != ".ply") fail(path, "unknown cloud format (expected .pcd or .ply)");
  checkReadable(path);
  pcl::PCLPointCloud2 blob;
  if (ext == ".pcd") {
    checkPcdHeader(path);
    pcl::PCDReader reader;
    runPcl(path, "not a readable PCD file", [&] { return reader.read(path, blob); });
  } else {
    pcl::PLYReader reader;
    runPcl(path, "not a readable PLY file", [&] { return reader.read(path, blob); });
  }
  return fromBlob(path, blob);
}

void writePly(const std::string& path, const std::vector<Eigen::Vector3f>& xyz,
              const std::vector<std::array<uint8_t, 3>>* rgb) {
  pcl::PointCloud<pcl::PointXYZRGB> pc;
  for (std::size_t i = 0; i < xyz.size(); ++i) {
    if (std::isnan(xyz[i].x())) continue;
    pcl::PointXYZRGB p;
    p.x = xyz[i].x();
    p.y = xyz[i].y();
    p.z = xyz[i].z();
    const std::array<uint8_t, 3> c = rgb ? (*rgb)[i] : std::array<uint8_t, 3>{200, 200, 200};
    p.r = c[0];
    p.g = c[1];
    p.b = c[2];
    pc.push_back(p);
  }
  if (pc.empty()) fail(path, "no points to write");
  pcl::PLYWriter writer;
  runPcl(path, "cannot write the PLY file", [&] { return writer.write(path, pc, true, false); });
  checkWritten(path);
}

}  // namespace cell::io
