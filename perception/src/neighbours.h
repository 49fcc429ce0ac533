#pragma once
// Private: fixed-radius neighbour lists, computed once per scan and shared by outlier removal,
// normal estimation and region growing (each stage used to build and query its own grid).
#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "perception/cloud.h"
#include "perception/config.h"

namespace cell::perception {

struct Neighbour {
  int j;     ///< index of the neighbour
  float d2;  ///< squared distance to it
};

/// The neighbours of point i (itself excluded) within `radius`, nb[i], in no particular order.
/// Rows live in per-thread blocks and are reached through pointers, so the lists move but do
/// not copy.
struct NeighbourLists {
  NeighbourLists() = default;
  NeighbourLists(NeighbourLists&&) = default;
  NeighbourLists& operator=(NeighbourLists&&) = default;
  NeighbourLists(const NeighbourLists&) = delete;
  NeighbourLists& operator=(const NeighbourLists&) = delete;

  std::span<const Neighbour> operator[](std::size_t i) const { return {first[i], count[i]}; }
  std::size_t size() const { return count.size(); }

  float radius = 0;
  std::vector<std::vector<Neighbour>> blocks;
  std::vector<const Neighbour*> first;
  std::vector<uint32_t> count;
};

/// All pairs closer than r. Points are binned into x/y columns of width >= r kept sorted by z and
/// cut into cells of height r; the points of one cell share their candidate ranges (9 binary
/// searches per cell, not per point) and read them from a contiguous sorted copy.
NeighbourLists radiusNeighbours(const std::vector<Eigen::Vector3f>& pts, float r);

/// Statistical outlier test on precomputed lists: keep[i] = 1 for points whose mean distance to
/// their k nearest neighbours is within mean + std_mul * sigma; points with fewer than k
/// neighbours in the lists are outliers.
std::vector<char> inlierMask(const NeighbourLists& nb, const OutlierConfig& cfg);

/// Normals and curvature of every point from itself and its listed neighbours closer than radius_m.
/// With `keep`, points with keep[i] == 0 are left out: their own normal is NaN and they are
/// nobody's neighbour (region growing skips NaN normals, so they join no region either).
void normalsFromNeighbours(Cloud& cloud, const NeighbourLists& nb, double radius_m, const Eigen::Vector3f& viewpoint,
                           const std::vector<char>* keep = nullptr);

/// Region growing over the listed neighbours closer than radius_m.
std::vector<std::vector<int>> growRegionsFrom(const Cloud& cloud, const NeighbourLists& nb, const RegionConfig& cfg,
                                              double radius_m);

}  // namespace cell::perception
