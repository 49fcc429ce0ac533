#pragma once
// Point cloud files for the tools: PCD (ascii / binary, organized or not) and PLY (ascii /
// binary little endian) vertices with x y z. Errors throw std::runtime_error naming the file.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "perception/cloud.h"

namespace cell::io {

/// Write an organized cloud as binary PCD with fields x y z intensity (WIDTH = cols).
void writePcd(const std::string& path, const perception::OrganizedCloud& cloud);
/// Read PCD or PLY (by extension). An unorganized file gives rows = 1.
perception::OrganizedCloud readCloud(const std::string& path);
/// Write points (NaNs skipped) as binary little-endian PLY, optionally with RGB per point.
void writePly(const std::string& path, const std::vector<Eigen::Vector3f>& xyz,
              const std::vector<std::array<uint8_t, 3>>* rgb = nullptr);

}  // namespace cell::io
