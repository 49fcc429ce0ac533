// Cloud files: every PCD encoding and PLY, written by PCL itself (not by our writer), read by
// readCloud; refusals name the file and the reason; seeded mutations of valid files never crash
// the readers (an answer or an error; a reader that spun would meet CTest's timeout).
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>

#include <catch2/catch.hpp>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <unistd.h>

#include "io/cloud_io.h"

namespace {

const std::string kDir = "/tmp/bincell_cloud_io_" + std::to_string(::getpid());

struct TempDir {
  TempDir() { std::filesystem::create_directories(kDir); }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(kDir, ec);
  }
};

// An organized 7 x 5 cloud with two NaN points, colours, normals and intensities.
pcl::PointCloud<pcl::PointXYZRGBNormal> organizedSample() {
  pcl::PointCloud<pcl::PointXYZRGBNormal> pc(5, 7);
  for (int r = 0; r < 7; ++r) {
    for (int c = 0; c < 5; ++c) {
      auto& p = pc.at(c, r);
      p.x = 0.01f * static_cast<float>(c) - 0.02f;
      p.y = 0.013f * static_cast<float>(r);
      p.z = 0.5f + 0.001f * static_cast<float>(r * c);
      p.r = static_cast<uint8_t>(10 * r);
      p.g = static_cast<uint8_t>(20 * c);
      p.b = 7;
      p.normal_x = 0;
      p.normal_y = 0;
      p.normal_z = 1;
    }
  }
  pc.at(1, 2).x = pc.at(1, 2).y = pc.at(1, 2).z = std::numeric_limits<float>::quiet_NaN();
  pc.at(4, 6).z = std::numeric_limits<float>::quiet_NaN();
  pc.is_dense = false;
  return pc;
}

void checkSame(const cell::perception::OrganizedCloud& c, const pcl::PointCloud<pcl::PointXYZRGBNormal>& pc, bool organized) {
  REQUIRE(c.xyz.size() == pc.size());
  CHECK(c.rows == (organized ? static_cast<int>(pc.height) : 1));
  CHECK(c.cols == (organized ? static_cast<int>(pc.width) : static_cast<int>(pc.size())));
  for (std::size_t i = 0; i < pc.size(); ++i) {
    const auto& p = pc[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      CHECK_FALSE(c.valid(i));
      continue;
    }
    REQUIRE(c.valid(i));
    CHECK(c.xyz[i].x() == Approx(p.x).margin(1e-6));
    CHECK(c.xyz[i].y() == Approx(p.y).margin(1e-6));
    CHECK(c.xyz[i].z() == Approx(p.z).margin(1e-6));
  }
}

std::string readError(const std::string& path) {
  try {
    cell::io::readCloud(path);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}
void spit(const std::string& path, const std::string& bytes) { std::ofstream(path, std::ios::binary) << bytes; }

}  // namespace

TEST_CASE("Cloud files: every PCD encoding PCL writes, organized and not, with extra fields") {
  TempDir dir;
  const auto pc = organizedSample();
  const std::string a = kDir + "/a.pcd", b = kDir + "/b.pcd", z = kDir + "/z.pcd";
  REQUIRE(pcl::io::savePCDFileASCII(a, pc) == 0);
  REQUIRE(pcl::io::savePCDFileBinary(b, pc) == 0);
  REQUIRE(pcl::io::savePCDFileBinaryCompressed(z, pc) == 0);
  CHECK(slurp(z).find("DATA binary_compressed") != std::string::npos);
  for (const std::string& f : {a, b, z}) {
    CAPTURE(f);
    checkSame(cell::io::readCloud(f), pc, true);
  }
  // Unorganized (HEIGHT 1), XYZ with intensity in PCL's float field; intensity kept.
  pcl::PointCloud<pcl::PointXYZI> flat;
  for (int i = 0; i < 50; ++i) {
    pcl::PointXYZI p;
    p.x = 0.001f * static_cast<float>(i);
    p.y = -0.002f * static_cast<float>(i);
    p.z = 0.7f;
    p.intensity = static_cast<float>(10 * i);
    flat.push_back(p);
  }
  const std::string fz = kDir + "/flat.pcd";
  REQUIRE(pcl::io::savePCDFileBinaryCompressed(fz, flat) == 0);
  const auto c = cell::io::readCloud(fz);
  REQUIRE(c.rows == 1);
  REQUIRE(c.cols == 50);
  CHECK(c.intensity[7] == 70);
  CHECK(c.xyz[49].x() == Approx(0.049).margin(1e-6));
  // Doubles for x y z (another tool's choice), written by PCL's writer from a raw blob.
  pcl::PCLPointCloud2 blob;
  blob.width = 2;
  blob.height = 1;
  blob.point_step = 24;
  blob.row_step = 48;
  for (const auto& [name, off] : {std::pair{"x", 0u}, {"y", 8u}, {"z", 16u}}) {
    pcl::PCLPointField f;
    f.name = name;
    f.offset = off;
    f.datatype = pcl::PCLPointField::FLOAT64;
    f.count = 1;
    blob.fields.push_back(f);
  }
  const double vals[6] = {0.25, -0.5, 0.75, 1.0, 2.0, 3.0};
  blob.data.resize(48);
  std::memcpy(blob.data.data(), vals, 48);
  pcl::PCDWriter writer;
  REQUIRE(writer.writeBinaryCompressed(kDir + "/d.pcd", blob) == 0);
  const auto d = cell::io::readCloud(kDir + "/d.pcd");
  REQUIRE(d.xyz.size() == 2);
  CHECK(d.xyz[0].y() == Approx(-0.5));
  CHECK(d.xyz[1].z() == Approx(3.0));
}

TEST_CASE("Cloud files: our writer's PCD in each encoding reads back the same organized cloud") {
  TempDir dir;
  cell::perception::OrganizedCloud c;
  c.resize(4, 6);
  for (std::size_t i = 0; i < c.xyz.size(); ++i) {
    if (i % 5 == 3) continue;  // NaN holes stay holes
    c.xyz[i] = Eigen::Vector3f(0.1f * static_cast<float>(i), 0.2f, 0.3f - 0.01f * static_cast<float>(i));
    c.intensity[i] = static_cast<uint16_t>(100 + i);
  }
  for (const auto e : {cell::io::PcdEncoding::Ascii, cell::io::PcdEncoding::Binary, cell::io::PcdEncoding::BinaryCompressed}) {
    const std::string f = kDir + "/ours_" + cell::io::toString(e) + ".pcd";
    cell::io::writePcd(f, c, e);
    CHECK(slurp(f).find(std::string("DATA ") + cell::io::toString(e)) != std::string::npos);
    const auto r = cell::io::readCloud(f);
    REQUIRE(r.rows == 4);
    REQUIRE(r.cols == 6);
    for (std::size_t i = 0; i < c.xyz.size(); ++i) {
      CAPTURE(cell::io::toString(e), i);
      REQUIRE(r.valid(i) == c.valid(i));
      if (!c.valid(i)) continue;
      CHECK((r.xyz[i] - c.xyz[i]).norm() < 1e-6f);
      CHECK(r.intensity[i] == c.intensity[i]);
    }
    // PCL reads our file as well.
    pcl::PointCloud<pcl::PointXYZ> back;
    REQUIRE(pcl::io::loadPCDFile(f, back) == 0);
    CHECK(back.width == 6);
    CHECK(back.height == 4);
  }
  CHECK_THROWS_AS(cell::io::pcdEncodingFromString("lzf"), std::invalid_argument);
}

TEST_CASE("Cloud files: PLY from PCL, ascii and binary, and ours") {
  TempDir dir;
  const auto pc = organizedSample();
  pcl::PointCloud<pcl::PointXYZRGBNormal> dense;
  for (const auto& p : pc)
    if (std::isfinite(p.x) && std::isfinite(p.z)) dense.push_back(p);
  const std::string a = kDir + "/a.ply", b = kDir + "/b.ply";
  REQUIRE(pcl::io::savePLYFileASCII(a, dense) == 0);
  REQUIRE(pcl::io::savePLYFileBinary(b, dense) == 0);
  for (const std::string& f : {a, b}) {
    CAPTURE(f);
    checkSame(cell::io::readCloud(f), dense, false);
  }
  // An ascii PLY with "nan" in a coordinate (another tool's way to keep a hole): a NaN point,
  // not a truncated file.
  spit(kDir + "/nan.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
       "1 2 3\nnan 1 2\n4 5 6\n");
  const auto n = cell::io::readCloud(kDir + "/nan.ply");
  REQUIRE(n.xyz.size() == 3);
  CHECK(n.valid(0));
  CHECK_FALSE(n.valid(1));
  CHECK(n.xyz[2].z() == Approx(6.0));
  // Our writer: PCL reads it.
  std::vector<Eigen::Vector3f> xyz{{0, 0, 1}, {std::nanf(""), 0, 0}, {1, 2, 3}};
  std::vector<std::array<uint8_t, 3>> rgb{{1, 2, 3}, {0, 0, 0}, {9, 9, 9}};
  cell::io::writePly(kDir + "/ours.ply", xyz, &rgb);
  pcl::PointCloud<pcl::PointXYZRGB> back;
  REQUIRE(pcl::io::loadPLYFile(kDir + "/ours.ply", back) == 0);
  REQUIRE(back.size() == 2);
  CHECK(back[1].z == Approx(3.0));
  CHECK(static_cast<int>(back[1].r) == 9);
}

TEST_CASE("Cloud files: each unreadable file is refused with its name and the reason") {
  TempDir dir;
  const auto pc = organizedSample();
  REQUIRE(pcl::io::savePCDFileBinary(kDir + "/good.pcd", pc) == 0);
  const std::string good = slurp(kDir + "/good.pcd");
  spit(kDir + "/empty.pcd", "");
  spit(kDir + "/newline.pcd", "\n");
  spit(kDir + "/trunc.pcd", good.substr(0, good.size() - 100));
  spit(kDir + "/noxyz.pcd", "VERSION 0.7\nFIELDS a b\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2\n");
  spit(kDir + "/huge.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 200000000\nHEIGHT 5\nPOINTS 1000000000\nDATA binary\n");
  spit(kDir + "/badnum.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1e3\nHEIGHT 1\nDATA ascii\n");
  spit(kDir + "/foo.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nFOO bar\nWIDTH 1\nHEIGHT 1\nDATA ascii\n1 2 3\n");
  spit(kDir + "/lzf.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nDATA lzf\n");
  spit(kDir + "/bad.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n");
  spit(kDir + "/cloud.xyz", "1 2 3\n");
  std::filesystem::create_directories(kDir + "/folder.pcd");
  const std::vector<std::pair<std::string, std::string>> cases{
      {"/missing.pcd", "no such file"},
      {"/folder.pcd", "is a directory"},
      {"/empty.pcd", "is empty"},
      {"/newline.pcd", "no DATA line"},
      {"/trunc.pcd", "truncated"},
      {"/noxyz.pcd", "no x y z"},
      {"/huge.pcd", "more points than any scan"},
      {"/badnum.pcd", "WIDTH '1e3' is not a whole number"},
      {"/lzf.pcd", "unknown DATA 'lzf'"},
      {"/foo.pcd", "unknown line 'FOO'"},  // PCL would return an empty cloud and success
      {"/bad.ply", "not a readable PLY file"},
      {"/cloud.xyz", "unknown cloud format"},
  };
  for (const auto& [name, reason] : cases) {
    const std::string e = readError(kDir + name);
    CAPTURE(name, e);
    CHECK_THAT(e, Catch::StartsWith(kDir + name + ": "));
    CHECK_THAT(e, Catch::Contains(reason));
  }
}

TEST_CASE("Cloud files: seeded mutations of valid files give a cloud or an error, never a crash") {
  TempDir dir;
  const auto pc = organizedSample();
  REQUIRE(pcl::io::savePCDFileASCII(kDir + "/s.pcd", pc) == 0);
  const std::string ascii = slurp(kDir + "/s.pcd");
  REQUIRE(pcl::io::savePCDFileBinary(kDir + "/s.pcd", pc) == 0);
  const std::string binary = slurp(kDir + "/s.pcd");
  REQUIRE(pcl::io::savePCDFileBinaryCompressed(kDir + "/s.pcd", pc) == 0);
  const std::string compressed = slurp(kDir + "/s.pcd");
  pcl::PointCloud<pcl::PointXYZ> dense;
  for (const auto& p : pc)
    if (std::isfinite(p.x) && std::isfinite(p.z)) dense.push_back({p.x, p.y, p.z});
  REQUIRE(pcl::io::savePLYFileASCII(kDir + "/s.ply", dense) == 0);
  const std::string ply_ascii = slurp(kDir + "/s.ply");
  REQUIRE(pcl::io::savePLYFileBinary(kDir + "/s.ply", dense) == 0);
  const std::string ply_binary = slurp(kDir + "/s.ply");
  std::mt19937_64 rng(20261216);
  const std::string tokens[] = {"0", "-1", "99999999999", "nan", "\n", " ", "1e9", "x", "DATA", "WIDTH"};
  int read_ok = 0, refused = 0;
  for (const auto& [seed_file, ext] : {std::pair{&ascii, ".pcd"}, {&binary, ".pcd"}, {&compressed, ".pcd"},
                                       {&ply_ascii, ".ply"}, {&ply_binary, ".ply"}}) {
    for (int k = 0; k < 300; ++k) {
      std::string m = *seed_file;
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int e = 0; e < edits && !m.empty(); ++e) {
        const std::size_t at = rng() % m.size();
        switch (rng() % 4) {
          case 0: m[at] = static_cast<char>(rng() & 0xff); break;                      // a byte flipped
          case 1: m.resize(at); break;                                                 // truncated
          case 2: m.erase(at, 1 + rng() % 16); break;                                  // bytes lost
          default: m.insert(at, tokens[rng() % (sizeof tokens / sizeof tokens[0])]); break;  // a token put in
        }
      }
      const std::string path = kDir + "/m" + ext;
      spit(path, m);
      try {
        const auto c = cell::io::readCloud(path);
        CHECK(c.xyz.size() == static_cast<std::size_t>(c.rows) * static_cast<std::size_t>(c.cols));
        CHECK(c.xyz.size() < 10'000'000);
        ++read_ok;
      } catch (const std::runtime_error& e) {
        CHECK_THAT(e.what(), Catch::StartsWith(path + ": "));
        ++refused;
      }
    }
  }
  CHECK(read_ok + refused == 1500);
  CHECK(refused > 100);  // the mutations did break files
}
