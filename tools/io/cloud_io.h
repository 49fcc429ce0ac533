#pragma once
// Point cloud files for the tools, through PCL's readers and writers (kept out of this header):
// PCD in every encoding (ascii, binary, binary_compressed), organized or not, and PLY (ascii or
// binary). Fields other than x y z (and intensity, which is kept) are ignored. Errors throw
// std::runtime_error as "PATH: reason".
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "perception/cloud.h"

namespace cell::io {

enum class PcdEncoding { Ascii, Binary, BinaryCompressed };
/// "ascii" | "binary" | "binary_compressed" (the PCD header's DATA word).
const char* toString(PcdEncoding e);
/// The encoding named as in a PCD header; throws std::invalid_argument otherwise.
PcdEncoding pcdEncodingFromString(const std::string& s);

/// Write an organized cloud as PCD with fields x y z (float) intensity (uint16), WIDTH = cols,
/// HEIGHT = rows, NaN points kept (the cloud stays organized).
void writePcd(const std::string& path, const perception::OrganizedCloud& cloud,
              PcdEncoding encoding = PcdEncoding::Binary);
/// Read PCD or PLY (by extension, any case). An unorganized file gives rows = 1. Points with a
/// non-finite coordinate are NaN. A missing, empty, directory or unreadable file, a header
/// without x y z, or data shorter than the header says are refused with the reason.
perception::OrganizedCloud readCloud(const std::string& path);
/// Write points (NaNs skipped) as binary PLY, optionally with RGB per point.
void writePly(const std::string& path, const std::vector<Eigen::Vector3f>& xyz,
              const std::vector<std::array<uint8_t, 3>>* rgb = nullptr);

}  // namespace cell::io
