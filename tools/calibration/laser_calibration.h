#pragma once
// The laser scanner's hand-eye calibration T_E_L from sweeps over a sphere of known radius:
// the views (planned from the rough sphere position and the nominal T_E_L), the problem's
// conditioning before anything moves, the sphere's points picked out of each sweep, and
// T_E_L with the sphere's centre in B solved together by robust Levenberg-Marquardt over
// every point's distance to the sphere, with the 1-sigma uncertainty of each parameter.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "common/geometry.h"
#include "common/rng.h"

namespace cell::calib {

/// One laser point (L frame: x along the line, z the range; y = 0) with the flange pose at its
/// profile's stamp and the sweep it came from.
struct SphereObservation {
  Pose T_B_E = Pose::Identity();
  Eigen::Vector3d p_L{0, 0, 0};
  int sweep = 0;
};

/// One straight sweep of the flange across the sphere.
struct SphereView {
  Pose start = Pose::Identity();  ///< T_B_E
  Pose end = Pose::Identity();
  double tilt_deg = 0, azimuth_deg = 0, spin_deg = 0;
};

struct ViewPlanOptions {
  double standoff_m = 0.35;
  double standoff_spread = 0.25;  ///< views at standoff x (1, 1 - spread, 1 + spread) in turn
  double max_tilt_deg = 30;
  int azimuths = 4;
  double sweep_half_m = 0.04;  ///< half the sweep's length (sphere radius + margin)
  double line_offset_m = 0;    ///< tilted views see the sphere this far off the line's middle (alternately each side)
};

/// Candidate views around the sphere (centre c_B): straight down at three spins, then rings
/// of tilt (max/2 and max) at `azimuths` directions, each at two spins, with the sphere off the
/// line's middle by line_offset_m to alternate sides; the stand-off varies. The flange poses follow
/// from `T_E_L` (the nominal calibration). Reach is the caller's business.
std::vector<SphereView> planSphereViews(const Eigen::Vector3d& c_B, const Pose& T_E_L, const ViewPlanOptions& o);

/// The laser line's geometry, for points predicted before moving.
struct LineGeometry {
  int points = 1280;
  double fan_angle_deg = 60;
  double z_min_m = 0.2, z_max_m = 0.9;
};

/// The points the sweeps would give on a perfect sphere (each sweep sampled at `profiles`
/// profiles, every `beam_step`-th beam), optionally with range noise. For the conditioning
/// check before moving, and for tests with known answers.
std::vector<SphereObservation> predictSphereObservations(const std::vector<SphereView>& views, const Pose& T_E_L,
                                                         const Eigen::Vector3d& c_B, double radius, const LineGeometry& g,
                                                         int profiles, int beam_step, double noise_m = 0, Rng* rng = nullptr);

/// The normalised problem's conditioning (9 parameters: T_E_L's rotation and translation, the
/// sphere's centre): the ratio of the largest to the smallest eigenvalue of the Gauss-Newton
/// matrix scaled to unit diagonal, and which parameter leads the weakest direction.
struct Conditioning {
  double condition = 0;
  std::string weakest;  ///< e.g. "laser y translation"
};
Conditioning sphereConditioning(const std::vector<SphereObservation>& obs, const Pose& T_E_L, const Eigen::Vector3d& c_B);

struct SolveOptions {
  double radius_m = 0.0125;
  double reject_sigmas = 4.0;
  double repeatability_m = 0;   ///< the robot's position error, one per sweep (in the covariance)
  double max_condition = 1e4;
  int max_iterations = 60;
};

struct LaserCalibration {
  bool ok = false;
  std::string reason;  ///< why not, when !ok
  Pose T_E_L = Pose::Identity();
  Eigen::Vector3d centre_B{0, 0, 0};
  double rms_m = 0;     ///< of the inliers' distances to the sphere
  int points = 0, inliers = 0, sweeps = 0, iterations = 0;
  double condition = 0;
  /// Parameter order: rotation of T_E_L about E's x, y, z [rad] (T_E_L = Exp(w) * T), its
  /// translation in E [m], the sphere's centre in B [m].
  Eigen::Matrix<double, 9, 9> covariance = Eigen::Matrix<double, 9, 9>::Zero();
  Eigen::Vector3d sigmaRotationRad() const { return covariance.diagonal().head<3>().cwiseSqrt(); }
  Eigen::Vector3d sigmaTranslationM() const { return covariance.diagonal().segment<3>(3).cwiseSqrt(); }
};

/// Solve from `T_E_L0` and `c0` (good within a few millimetres and degrees). Refuses (ok false,
/// with the reason) a pose set that does not determine the parameters, too few points, or a
/// solution that does not converge.
LaserCalibration solveLaserSphere(const std::vector<SphereObservation>& obs, const Pose& T_E_L0, const Eigen::Vector3d& c0,
                                  const SolveOptions& o);

/// The sphere's points in one sweep: those (transformed with `T_E_L`) within `search_m` of
/// `c_B`, then a seeded RANSAC sphere of the known radius picks the ones on it (inlier band
/// `band_m`). Its indexes into `obs` (which holds one sweep), and the sweep's centre.
std::vector<std::size_t> sphereInliers(const std::vector<SphereObservation>& obs, const Pose& T_E_L, const Eigen::Vector3d& c_B,
                                       double radius, double search_m, double band_m, Eigen::Vector3d* centre = nullptr);

/// Rotation vector of R (angle times unit axis) and its inverse.
Eigen::Vector3d logRotation(const Eigen::Matrix3d& R);
Eigen::Matrix3d expRotation(const Eigen::Vector3d& w);

}  // namespace cell::calib
