#include "cloud_io.h"

#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace cell::io {
namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw std::runtime_error(path + ": " + what);
}

struct Field {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
  int offset = 0;
};

double readScalar(const char* p, const Field& f) {
  if (f.type == 'F' && f.size == 4) { float v; std::memcpy(&v, p, 4); return v; }
  if (f.type == 'F' && f.size == 8) { double v; std::memcpy(&v, p, 8); return v; }
  if (f.type == 'U' && f.size == 1) return static_cast<uint8_t>(*p);
  if (f.type == 'U' && f.size == 2) { uint16_t v; std::memcpy(&v, p, 2); return v; }
  if (f.type == 'U' && f.size == 4) { uint32_t v; std::memcpy(&v, p, 4); return v; }
  if (f.type == 'I' && f.size == 1) return static_cast<int8_t>(*p);
  if (f.type == 'I' && f.size == 2) { int16_t v; std::memcpy(&v, p, 2); return v; }
  if (f.type == 'I' && f.size == 4) { int32_t v; std::memcpy(&v, p, 4); return v; }
  return 0;
}

perception::OrganizedCloud readPcd(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open");
  std::vector<Field> fields;
  int width = 0, height = 1;
  std::string data;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key == "FIELDS") {
      for (std::string n; ls >> n;) fields.push_back({n});
    } else if (key == "SIZE") {
      for (auto& f : fields) ls >> f.size;
    } else if (key == "TYPE") {
      for (auto& f : fields) ls >> f.type;
    } else if (key == "COUNT") {
      for (auto& f : fields) ls >> f.count;
    } else if (key == "WIDTH") {
      ls >> width;
    } else if (key == "HEIGHT") {
      ls >> height;
    } else if (key == "DATA") {
      ls >> data;
      break;
    }
  }
  if (fields.empty() || width <= 0 || height <= 0) fail(path, "incomplete PCD header");
  int stride = 0;
  int ix = -1, iy = -1, iz = -1, ii = -1;
  for (int k = 0; k < static_cast<int>(fields.size()); ++k) {
    fields[k].offset = stride;
    stride += fields[k].size * fields[k].count;
    if (fields[k].name == "x") ix = k;
    if (fields[k].name == "y") iy = k;
    if (fields[k].name == "z") iz = k;
    if (fields[k].name == "intensity") ii = k;
  }
  if (ix < 0 || iy < 0 || iz < 0) fail(path, "PCD has no x y z fields");
  perception::OrganizedCloud c;
  c.resize(height, width);
  const std::size_t n = static_cast<std::size_t>(width) * height;
  if (data == "binary") {
    std::vector<char> buf(n * stride);
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    if (static_cast<std::size_t>(in.gcount()) != buf.size()) fail(path, "PCD data is truncated");
    for (std::size_t i = 0; i < n; ++i) {
      const char* p = buf.data() + i * stride;
      c.xyz[i] = Eigen::Vector3f(static_cast<float>(readScalar(p + fields[ix].offset, fields[ix])),
                                 static_cast<float>(readScalar(p + fields[iy].offset, fields[iy])),
                                 static_cast<float>(readScalar(p + fields[iz].offset, fields[iz])));
      if (ii >= 0) c.intensity[i] = static_cast<uint16_t>(readScalar(p + fields[ii].offset, fields[ii]));
    }
  } else if (data == "ascii") {
    for (std::size_t i = 0; i < n; ++i) {
      std::vector<double> vals(fields.size());
      for (auto& v : vals) {
        std::string tok;
        if (!(in >> tok)) fail(path, "PCD data is truncated");
        v = (tok == "nan" || tok == "NaN") ? std::numeric_limits<double>::quiet_NaN() : std::stod(tok);
      }
      c.xyz[i] = Eigen::Vector3d(vals[ix], vals[iy], vals[iz]).cast<float>();
      if (ii >= 0) c.intensity[i] = static_cast<uint16_t>(vals[ii]);
    }
  } else {
    fail(path, "unsupported PCD DATA '" + data + "' (ascii or binary)");
  }
  return c;
}

perception::OrganizedCloud readPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open");
  std::string line;
  std::getline(in, line);
  if (line.rfind("ply", 0) != 0) fail(path, "not a PLY file");
  std::string format;
  std::size_t vertices = 0;
  bool in_vertex = false;
  std::vector<Field> props;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key == "format") ls >> format;
    else if (key == "element") {
      std::string name;
      std::size_t count;
      ls >> name >> count;
      in_vertex = name == "vertex";
      if (in_vertex) vertices = count;
      else if (count > 0 && vertices == 0) fail(path, "PLY elements before vertex are not supported");
    } else if (key == "property" && in_vertex) {
      std::string type, name;
      ls >> type >> name;
      Field f{name};
      if (type == "float" || type == "float32") { f.type = 'F'; f.size = 4; }
      else if (type == "double" || type == "float64") { f.type = 'F'; f.size = 8; }
      else if (type == "uchar" || type == "uint8") { f.type = 'U'; f.size = 1; }
      else if (type == "ushort" || type == "uint16") { f.type = 'U'; f.size = 2; }
      else if (type == "int" || type == "int32") { f.type = 'I'; f.size = 4; }
      else if (type == "uint" || type == "uint32") { f.type = 'U'; f.size = 4; }
      else fail(path, "unsupported PLY property type " + type);
      props.push_back(f);
    } else if (key == "end_header") break;
  }
  int stride = 0, ix = -1, iy = -1, iz = -1;
  for (int k = 0; k < static_cast<int>(props.size()); ++k) {
    props[k].offset = stride;
    stride += props[k].size;
    if (props[k].name == "x") ix = k;
    if (props[k].name == "y") iy = k;
    if (props[k].name == "z") iz = k;
  }
  if (ix < 0 || iy < 0 || iz < 0) fail(path, "PLY vertex has no x y z");
  perception::OrganizedCloud c;
  c.resize(1, static_cast<int>(vertices));
  if (format == "binary_little_endian") {
    std::vector<char> buf(vertices * stride);
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    if (static_cast<std::size_t>(in.gcount()) != buf.size()) fail(path, "PLY data is truncated");
    for (std::size_t i = 0; i < vertices; ++i) {
      const char* p = buf.data() + i * stride;
      c.xyz[i] = Eigen::Vector3d(readScalar(p + props[ix].offset, props[ix]),
                                 readScalar(p + props[iy].offset, props[iy]),
                                 readScalar(p + props[iz].offset, props[iz])).cast<float>();
    }
  } else if (format == "ascii") {
    for (std::size_t i = 0; i < vertices; ++i) {
      std::vector<double> vals(props.size());
      for (auto& v : vals)
        if (!(in >> v)) fail(path, "PLY data is truncated");
      c.xyz[i] = Eigen::Vector3d(vals[ix], vals[iy], vals[iz]).cast<float>();
    }
  } else {
    fail(path, "unsupported PLY format '" + format + "'");
  }
  return c;
}

}  // namespace

void writePcd(const std::string& path, const perception::OrganizedCloud& cloud) {
  std::ofstream out(path, std::ios::binary);
  if (!out) fail(path, "cannot write");
  out << "# .PCD v0.7 - bincell organized scan in the base frame B [m]\n"
      << "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 2\nTYPE F F F U\nCOUNT 1 1 1 1\n"
      << "WIDTH " << cloud.cols << "\nHEIGHT " << cloud.rows << "\nVIEWPOINT 0 0 0 1 0 0 0\n"
      << "POINTS " << cloud.xyz.size() << "\nDATA binary\n";
  std::vector<char> buf(cloud.xyz.size() * 14);
  for (std::size_t i = 0; i < cloud.xyz.size(); ++i) {
    std::memcpy(&buf[i * 14], cloud.xyz[i].data(), 12);
    std::memcpy(&buf[i * 14 + 12], &cloud.intensity[i], 2);
  }
  out.write(buf.data(), static_cast<std::streamsize>(buf.size()));
  if (!out) fail(path, "write failed");
}

perception::OrganizedCloud readCloud(const std::string& path) {
  const auto dot = path.find_last_of('.');
  const std::string ext = dot == std::string::npos ? "" : path.substr(dot + 1);
  if (ext == "pcd") return readPcd(path);
  if (ext == "ply") return readPly(path);
  fail(path, "unknown cloud format (expected .pcd or .ply)");
}

void writePly(const std::string& path, const std::vector<Eigen::Vector3f>& xyz,
              const std::vector<std::array<uint8_t, 3>>* rgb) {
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < xyz.size(); ++i)
    if (!std::isnan(xyz[i].x())) idx.push_back(i);
  std::ofstream out(path, std::ios::binary);
  if (!out) fail(path, "cannot write");
  out << "ply\nformat binary_little_endian 1.0\nelement vertex " << idx.size()
      << "\nproperty float x\nproperty float y\nproperty float z\n";
  if (rgb) out << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out << "end_header\n";
  for (std::size_t i : idx) {
    out.write(reinterpret_cast<const char*>(xyz[i].data()), 12);
    if (rgb) out.write(reinterpret_cast<const char*>((*rgb)[i].data()), 3);
  }
}

}  // namespace cell::io
