#pragma once
// Sub-voxel rims from the raw scan (private to perception): a face's circle found on voxel
// centroids is refitted through the outermost raw points of each sector that lie in its plane
// (within the band) with nothing higher beyond them. The rows of the organized cloud whose
// bounding boxes meet the face are the only ones read, and of those the blocks of points whose
// boxes do.
#include <utility>
#include <vector>

#include "perception/pipeline.h"
#include "perception/preprocess.h"

namespace cell::perception {

class RawRims {
 public:
  /// Rows as the cloud says when they match its points, else one row (an unorganized cloud).
  /// The cloud must outlive this.
  explicit RawRims(const OrganizedCloud& c);

  /// Refits d's circle (d.centroid, d.radius_m, about d.axis at d.rim_height_m); with
  /// `min_coverage` the refit is taken only when it covers that much.
  /// The raw points are looked for in a ring about the circle being refitted, so a circle found
  /// far off on the voxels (a face whose outer voxels were lost: a dark top, sparse at its edge)
  /// clips the true rim on its far side: the refit is made again about its own result until it
  /// settles (or until a refit is covered less than the one before it), within kMaxSteps and no
  /// farther than kMaxShiftVoxels from the first circle.
  void refine(Detection& d, const PerceptionConfig& cfg, const Scale& scale, double min_coverage) const;

  static constexpr int kMaxSteps = 4;
  static constexpr double kMaxShiftVoxels = 3.0;

 private:
  struct Circle {
    Eigen::Vector2d centre{0, 0};
    double radius = 0, coverage = 0;
  };
  /// One refit about the circle (centre `c` on the rim's plane, `radius`, normal `n`); the
  /// circle found is in the (e1, e2) plane about `c`.
  bool refitOnce(const Eigen::Vector3d& c, double radius, const Eigen::Vector3d& n, const PerceptionConfig& cfg,
                 const Scale& scale, Circle& out, Eigen::Vector3d& e1, Eigen::Vector3d& e2) const;
  void buildBoxes();
  static bool rowsMatch(const OrganizedCloud& c);

  using Box = std::pair<Eigen::Vector3f, Eigen::Vector3f>;  ///< min and max corner
  static constexpr int kBlockCols = 64;  ///< a row's points are also boxed in blocks of this many

  const OrganizedCloud& c_;
  int rows_, cols_;
  std::vector<Box> boxes_;        ///< one per row
  std::vector<Box> block_boxes_;  ///< per row, one per kBlockCols points
};

}  // namespace cell::perception
