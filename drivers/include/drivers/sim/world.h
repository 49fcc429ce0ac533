#pragma once
// The simulated cell's world: a bin on a table and objects as solids of revolution, all in
// the robot base frame B, metres. Ground truth for every test and benchmark.
#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "common/config_types.h"
#include "common/geometry.h"

namespace cell::sim {

enum class ObjectKind { Pellet, StandingPellet, BigPellet, Can, Tube, Bottle };
enum class Material { DarkMatte, WhiteGlossy, Transparent, Metal };
const char* toString(ObjectKind k);
const char* toString(Material m);

/// Shape details of real objects (all in metres; 0 = the plain solid).
struct ShapeDetail {
  double chamfer_m = 0;     ///< pellets: 45-degree chamfer at both end edges
  double rim_bead_m = 0;    ///< cans: rolled rim standing out of the body at both ends
  double lid_recess_m = 0;  ///< cans: lid this far below the rim's top
  double dome_m = 0;        ///< cans: concave bottom, this high at the axis
  double wall_m = 0;        ///< tubes: open at both ends with this wall thickness
};

/// An object: solid of revolution about the z axis of its frame O, origin at the middle of its
/// axial extent. Its meridian `outline` is a closed, simple polygon in (rho, z), rho >= 0,
/// counter-clockwise (outward normal of the edge a->b is (b.z - a.z, a.rho - b.rho)); edges on
/// the axis are no surface. Cylinders, chamfered pellets, cans with rims and a domed bottom,
/// open tubes (a polygon that does not touch the axis) and bottles are all outlines.
struct SimObject {
  int id = 0;
  ObjectKind kind = ObjectKind::Pellet;
  Material material = Material::DarkMatte;
  Pose T_B_O = Pose::Identity();
  double radius = 0.012;  ///< body radius [m] (the part a grasp takes)
  double length = 0.05;   ///< total axial length [m]
  std::vector<Eigen::Vector2d> outline;
  double bound_radius = 0;  ///< largest distance of the surface from the origin
  bool present = true;

  /// Any outline (closed implicitly from the last point to the first).
  static SimObject revolve(int id, ObjectKind kind, Material m, double radius,
                           std::vector<Eigen::Vector2d> outline);
  static SimObject cylinder(int id, ObjectKind kind, Material m, double radius, double length,
                            const ShapeDetail& detail = {});
  static SimObject bottle(int id, Material m, double radius, double length, double neck_radius,
                          double shoulder_length, double neck_length);

  double boundingRadius() const { return bound_radius; }
  Eigen::Vector3d axis() const { return T_B_O.linear().col(2); }
  /// True when p_B lies inside the solid (grown by `margin`, shrunk when negative).
  bool contains(const Eigen::Vector3d& p_B, double margin = 0.0) const;
  /// Distance from p_B to the surface (positive outside) and the outward normal at the
  /// nearest surface point.
  double surfaceDistance(const Eigen::Vector3d& p_B, Eigen::Vector3d* normal_B = nullptr) const;
  /// Surface sample points in O, about `spacing` apart (used for contact tests).
  std::vector<Eigen::Vector3d> surfaceSamples(double spacing) const;
};

struct Hit {
  double t = 0;                ///< ray parameter (distance for a unit direction)
  Eigen::Vector3d p{0, 0, 0};  ///< hit point in B
  Eigen::Vector3d n{0, 0, 1};  ///< outward unit normal in B
  int object = -1;             ///< index into objects(); -1 floor/table, -2 wall, -5 a fixture (the calibration sphere, its post)
  double albedo = 0;
};

/// A wall of the bin: an oriented box.
struct Box {
  Pose T_B_box = Pose::Identity();
  Eigen::Vector3d half{0, 0, 0};
};

/// A calibration sphere on a square post that stands on the table.
struct SphereFixture {
  Eigen::Vector3d centre{0, 0, 0};
  double radius = 0.0125;
  Box post;
};
constexpr int kFixtureHit = -5;

/// A chessboard: squares of `square` in its x-y plane, `corners` inner corners, the first at
/// the frame's origin, one white square's margin around; its z is the face's normal.
struct BoardFixture {
  Pose T_B_board = Pose::Identity();
  int corners_x = 9, corners_y = 6;
  double square = 0.02;
};

class World {
 public:
  World(const BinGeometry& bin, double floor_albedo, double wall_albedo);

  const BinGeometry& bin() const { return bin_; }
  const Pose& T_B_bin() const { return T_B_bin_; }
  const std::vector<Box>& walls() const { return walls_; }
  /// The bin moved (pushed, put back) to T_B_bin with everything in it: walls and objects
  /// keep their place in the bin's frame. Fixtures outside the bin (sphere, board) stay.
  void moveBin(const Pose& T_B_bin);
  /// Place a calibration sphere (centre in B) on a post of `post_half_m` down to the table.
  void addSphere(const Eigen::Vector3d& centre_B, double radius, double post_half_m);
  const std::vector<SphereFixture>& spheres() const { return spheres_; }
  void addBoard(const BoardFixture& b) { boards_.push_back(b); }
  std::vector<SimObject>& objects() { return objects_; }
  const std::vector<SimObject>& objects() const { return objects_; }
  int presentCount() const;
  /// Material albedo lookup used by the renderers.
  void setObjectAlbedo(Material m, double albedo) { albedo_[static_cast<int>(m)] = albedo; }
  double albedoOf(Material m) const { return albedo_[static_cast<int>(m)]; }

  /// First intersection of the ray o + t d (d unit) with t in (t_min, t_max). `skip` is an
  /// object index to ignore (-1 none). `candidates` restricts the objects tested (null: all).
  /// `pixel_rad`: the angle a camera pixel subtends (0 for the laser's beams): a board's
  /// squares are then averaged over the pixel's footprint, as a real sensor integrates them.
  bool raycast(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double t_max,
               Hit& hit, int skip = -1, const std::vector<int>* candidates = nullptr, double pixel_rad = 0) const;

  /// True when object `i` interpenetrates another present object, a wall or the floor.
  bool collides(const SimObject& obj, int self_index, double margin) const;

  /// Ground truth as JSON text (objects with pose, size, kind, material, presence).
  std::string truthJson() const;

 private:
  BinGeometry bin_;
  Pose T_B_bin_;
  std::vector<Box> walls_;
  std::vector<SphereFixture> spheres_;
  std::vector<BoardFixture> boards_;
  std::vector<SimObject> objects_;
  double floor_albedo_;
  double wall_albedo_;
  double albedo_[4] = {0.08, 0.85, 0.3, 0.6};
};

/// Ray / primitive intersections (exposed for tests). Return the smallest t in (t_min, t_max).
bool intersectObject(const SimObject& obj, const Eigen::Vector3d& o_B, const Eigen::Vector3d& d_B,
                     double t_min, double t_max, double& t, Eigen::Vector3d& n_B);
bool intersectSphere(const Eigen::Vector3d& centre, double radius, const Eigen::Vector3d& o_B,
                     const Eigen::Vector3d& d_B, double t_min, double t_max, double& t, Eigen::Vector3d& n_B);
bool intersectBox(const Box& box, const Eigen::Vector3d& o_B, const Eigen::Vector3d& d_B,
                  double t_min, double t_max, double& t, Eigen::Vector3d& n_B);

}  // namespace cell::sim
