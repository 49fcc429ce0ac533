#pragma once
// Uncertainty of an estimated grasp point: the centroid (and approach normal) as a Gaussian.
//
// Analytic model, first order. A scan is a straight sweep at constant flange orientation R;
// the point of profile i is p_i = f_i + R (p_E,i) with f_i the flange position. Errors:
//  - laser range noise sigma_r per point, along its beam: averages over the N points of the
//    fit, Cov = sigma_r^2 / N * d d^T (d the beam direction at the centroid);
//  - scanner-to-flange calibration (translation dt, rotation dth, in E, the same for the whole
//    scan): dc = R dt + (R dth) x (c - f_c), f_c the flange position when the laser crossed c;
//  - robot repeatability: the flange off by e (isotropic, per scan): dc = e;
//  - point sampling (profile spacing and point pitch): the patch ends, so the midpoint,
//    move by a fraction of a spacing: spacing^2 / 12 in the surface plane;
//  - for top faces centred from the camera image: camera-to-flange translation and rotation
//    the same way about the camera position.
// The normal turns with the calibration rotation and tilts with the range noise over the
// patch's spread: Cov_n = (sigma_th^2 + sigma_r^2 / (N s^2)) (I - n n^T).
#include <Eigen/Core>
#include <optional>
#include <vector>

#include "common/geometry.h"

namespace cell::perception {

struct UncertaintyConfig {
  double range_sigma_m = 0.0001;              ///< laser range noise, 1 sigma
  double scanner_translation_sigma_m = 0.0005;  ///< T_E_L calibration, per axis
  double scanner_rotation_sigma_deg = 0.05;
  double camera_translation_sigma_m = 0.0005;   ///< T_E_C calibration, per axis
  double camera_rotation_sigma_deg = 0.05;
  double repeatability_m = 0.00005;           ///< robot position repeatability, 1 sigma per axis
  double profile_spacing_m = 0.0003;          ///< sweep speed / profile rate
  double point_pitch_m = 0.0005;              ///< point spacing along the laser line
  double level = 0.95;                        ///< confidence of the ellipsoid
  double grid_step_m = 0.00075;               ///< correction grid step along each principal axis (<= 2x the grasp's position tolerance)
  int grid_max_points = 64;

  template <class V>
  void visit(V& v) {
    v("range_sigma_m", range_sigma_m, 0.0, 0.01);
    v("scanner_translation_sigma_m", scanner_translation_sigma_m, 0.0, 0.05);
    v("scanner_rotation_sigma_deg", scanner_rotation_sigma_deg, 0.0, 5.0);
    v("camera_translation_sigma_m", camera_translation_sigma_m, 0.0, 0.05);
    v("camera_rotation_sigma_deg", camera_rotation_sigma_deg, 0.0, 5.0);
    v("repeatability_m", repeatability_m, 0.0, 0.01);
    v("profile_spacing_m", profile_spacing_m, 0.0, 0.05);
    v("point_pitch_m", point_pitch_m, 0.0, 0.05);
    v("level", level, 0.5, 0.9999);
    v("grid_step_m", grid_step_m, 0.0001, 0.05);
    v("grid_max_points", grid_max_points, 1, 10000);
  }
};

/// Where the scan was taken from, for the propagation.
struct ScanGeometry {
  Pose T_B_E_start = Pose::Identity();          ///< flange at the start of the sweep
  Eigen::Vector3d direction{0, 1, 0};           ///< unit sweep direction in B
  Pose T_E_L = Pose::Identity();                ///< scanner on the flange
  /// Flange position when the laser plane crossed `p` (the sweep is a straight line).
  Eigen::Vector3d flangeAt(const Eigen::Vector3d& p) const;
};

struct PoseUncertainty {
  Eigen::Matrix3d centroid_cov = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d normal_cov = Eigen::Matrix3d::Zero();
};

/// Analytic covariance of an estimate at `centroid` with approach normal `normal` from
/// `inliers` points spread `spread_m` (rms distance from the centroid across the surface).
/// `camera_centred`: the centroid came from the camera image (top faces), with T_B_C.
/// For a cylinder (`radius_m` > 0 with its `axis`), the normal is the middle of the visible
/// arc: the arc's ends move by a sampling step, turning the normal about the axis by
/// step^2 / (24 r^2) in variance.
PoseUncertainty analyticUncertainty(const Eigen::Vector3d& centroid, const Eigen::Vector3d& normal, int inliers,
                                    double spread_m, const ScanGeometry& scan, const UncertaintyConfig& cfg,
                                    const Pose* T_B_C = nullptr, double radius_m = 0,
                                    const Eigen::Vector3d& axis = Eigen::Vector3d::Zero());

/// Mean and covariance of samples (K >= 2), the empirical model.
struct Gaussian3 {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  int n = 0;
};
Gaussian3 sampleGaussian(const std::vector<Eigen::Vector3d>& samples);

/// Chi-square quantile for 3 degrees of freedom (exact inversion of the CDF).
double chiSquare3Quantile(double level);

/// The equal-density ellipsoid {x: (x - c)^T S^-1 (x - c) <= chi2_3(level)}.
struct Ellipsoid {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();  ///< columns: unit principal axes
  Eigen::Vector3d semi_axes_m = Eigen::Vector3d::Zero();  ///< sqrt(chi2 * eigenvalue), descending
  double level = 0.95;
  double mahalanobis2(const Eigen::Vector3d& x) const;
  bool contains(const Eigen::Vector3d& x) const;
};
Ellipsoid confidenceEllipsoid(const Eigen::Vector3d& centre, const Eigen::Matrix3d& cov, double level);

/// Correction offsets inside the ellipsoid (relative to its centre): a grid along the principal
/// axes with `step_m` spacing, bounded by the semi-axes, ordered by likelihood (Mahalanobis
/// distance, nearest first; ties in a fixed order). The centre itself is not included: it is
/// the first attempt.
std::vector<Eigen::Vector3d> correctionGrid(const Ellipsoid& e, const Eigen::Matrix3d& cov, double step_m, int max_points);

}  // namespace cell::perception
