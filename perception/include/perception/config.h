#pragma once
#include "perception/uncertainty.h"
// Config structs of the perception module (one per stage, assembled in PerceptionConfig).
#include <array>
#include <cstdint>
#include <string>

namespace cell::perception {

struct CropConfig {
  double wall_margin_m = 0.006;   ///< points closer than this to an inner wall face are dropped
  double floor_margin_m = 0.003;  ///< points below this height above the floor are dropped
  template <class V>
  void visit(V& v) {
    v("wall_margin_m", wall_margin_m, 0.0, 0.2);
    v("floor_margin_m", floor_margin_m, -0.05, 0.2);
  }
};

struct OutlierConfig {
  int k = 8;                ///< neighbours for the mean distance
  double std_mul = 2.0;     ///< keep mean distance <= mean + std_mul * sigma
  template <class V>
  void visit(V& v) {
    v("k", k, 1, 64);
    v("std_mul", std_mul, 0.1, 10.0);
  }
};

/// Region growing (Algorithm 1 of the published method).
struct RegionConfig {
  double angle_deg = 15.0;     ///< a neighbour joins when its normal is within this angle
  double curvature = 0.04;     ///< a member becomes a seed when its curvature is below this
  int min_size = 40;
  int max_size = 200000;
  double retry_curvature = 0;  ///< above `curvature`: what is left in too small regions is grown again with this seed threshold
  template <class V>
  void visit(V& v) {
    v("angle_deg", angle_deg, 0.1, 90.0);
    v("curvature", curvature, 0.0, 1.0);
    v("min_size", min_size, 1, 10000000);
    v("max_size", max_size, 1, 100000000);
    v("retry_curvature", retry_curvature, 0.0, 1.0);
  }
};

struct EstimatorConfig {
  std::string method = "msac";  ///< msac | ransac | deterministic | pcl
  double inlier_m = 0.0008;     ///< metric inlier threshold: |distance to axis - radius|
  double normal_deg = 20.0;     ///< normal-angle inlier test (vs the radial direction)
  double confidence = 0.999;    ///< adaptive iteration count
  int max_iterations = 2000;
  double min_radius_m = 0.004;
  double max_radius_m = 0.08;
  uint64_t seed = 1;
  double known_radius_m = 0.012;  ///< deterministic baseline: object size from config
  double known_length_m = 0.05;
  template <class V>
  void visit(V& v) {
    v.choice("method", method, {"msac", "ransac", "deterministic", "pcl"});
    v("inlier_m", inlier_m, 1e-6, 0.05);
    v("normal_deg", normal_deg, 0.5, 90.0);
    v("confidence", confidence, 0.5, 0.999999);
    v("max_iterations", max_iterations, 1, 1000000);
    v("min_radius_m", min_radius_m, 0.0005, 1.0);
    v("max_radius_m", max_radius_m, 0.001, 2.0);
    v("seed", seed);
    v("known_radius_m", known_radius_m, 0.0005, 1.0);
    v("known_length_m", known_length_m, 0.001, 2.0);
  }
};

/// Top faces of standing objects, found as circles in the camera image.
struct TopFaceConfig {
  double prior_slope = 0.5;       ///< radius prior [m] = slope * patch size [m] + intercept
  double prior_intercept = 0.0005;
  double prior_tolerance = 0.3;   ///< Hough radius range from the patch size: prior * (1 - tol .. 1 + 2 tol)
  double rim_tolerance = 0.08;    ///< ... and around the laser rim's circle: rim * (1 +- tol)
  double mask_margin_px = 12;     ///< dilation of the projected patch mask
  /// The circle found is widened to the outermost edge concentric with it out to this ratio
  /// (a lid inside its rim, a face inside its chamfer); 1 keeps the circle found.
  double outer_edge_ratio = 1.15;
  double clahe_clip = 2.0;
  double canny_high = 60;
  double accumulator = 12;
  double max_tilt_deg = 35;       ///< planar patches tilted more than this are end caps, not top faces
  /// Around a top face (within ring_per_voxel voxels of it) at most this share of the points
  /// may continue its plane (within max(rim_drop_per_noise x noise, rim_drop_per_voxel x
  /// voxel)): a face drops away at its rim; a piece of a table does not.
  double max_coplanar_ring = 0.5;
  double ring_per_voxel = 2.5;
  double rim_drop_per_noise = 4.0;
  double rim_drop_per_voxel = 1.5;
  /// The face's circle from the laser alone, through the rim points where the surface drops
  /// away (not where a neighbour covers it or nothing is seen): used when at least
  /// rim_min_points sectors (of 72) give such points, covering rim_min_coverage of the circle.
  int rim_min_points = 8;
  double rim_min_coverage = 0.25;
  double rim_tolerance_per_voxel = 1.0;  ///< rim points off the circle by more are left out
  double rim_bias_per_voxel = 0.85;      ///< added to the radius: outermost voxel centroids lie inside the rim
  /// The rim's circle refitted through the raw scan points (sub-voxel; organized clouds, laser
  /// only): the outermost in-plane point per sector, off the circle by at most
  /// rim_raw_tolerance_per_spacing x the point spacing, plus rim_raw_bias_per_spacing x spacing.
  bool rim_raw = true;
  double rim_raw_tolerance_per_spacing = 1.0;
  /// The outermost sample of a sector lies inside the face's true edge (the next sample along
  /// the scan fell beyond it): about 0.3 spacings on average. In bench-accuracy's realistic
  /// bins the standing radius bias is -0.35 mm at 0 and +0.005 mm at 0.3.
  double rim_raw_bias_per_spacing = 0.3;
  double rim_raw_over_image = 0.25;  ///< the raw rim replaces the camera's circle when it covers this much
  /// A face inside a rim at most this much higher all around is a recessed lid: the top's
  /// circle is the rim's.
  double recess_max_m = 0.006;
  /// A region that is not planar as a whole is a face when at least min_flat_core of its
  /// points have normals within step_normal_deg of its plane and they are planar by themselves
  /// (a can's lid grown together with its rim and bead): the face is those points.
  double step_normal_deg = 10.0;
  double min_flat_core = 0.5;
  /// A region is also planar when its points lie within this x the cloud's measured noise of
  /// their plane (RMS) and its outline is not a strip (breadth at least half its length): a
  /// small face seen with a noisy sensor (a dark pellet's top) has a surface variation above
  /// planar_curvature_max but is as flat as the sensor can tell. It decides for the region as
  /// a whole; the cuts to a flat core, a layer or a face band keep the variation's test. 0: off.
  double planar_rms_per_noise = 1.0;
  /// The face's points within 0.35 radius of its centre, against that disc's share of the
  /// area: below this the face is a ring (an open tube's end) and not graspable.
  double min_centre_fill = 0.25;
  /// A face whose circle neither the rim nor the camera gave (only the patch's size) is not
  /// graspable: the next scan, with its neighbours gone, sees more of it.
  bool require_rim = true;
  /// Open tube ends from the points no region took: linked where they rise less than
  /// ring_max_slope_deg, at least ring_min_points of them, in a plane facing the sensor, on a
  /// circle covering ring_min_coverage of it, nothing inside at their height.
  bool ring_detect = true;
  int ring_min_points = 20;
  double ring_max_slope_deg = 30;
  double ring_min_coverage = 0.5;
  template <class V>
  void visit(V& v) {
    v("ring_detect", ring_detect);
    v("ring_min_points", ring_min_points, 3, 100000);
    v("ring_max_slope_deg", ring_max_slope_deg, 0.0, 89.0);
    v("ring_min_coverage", ring_min_coverage, 0.0, 1.0);
    v("recess_max_m", recess_max_m, 0.0, 0.1);
    v("step_normal_deg", step_normal_deg, 0.0, 45.0);
    v("min_flat_core", min_flat_core, 0.0, 1.0);
    v("planar_rms_per_noise", planar_rms_per_noise, 0.0, 10.0);
    v("rim_raw", rim_raw);
    v("rim_raw_tolerance_per_spacing", rim_raw_tolerance_per_spacing, 0.05, 20.0);
    v("rim_raw_bias_per_spacing", rim_raw_bias_per_spacing, -5.0, 5.0);
    v("rim_raw_over_image", rim_raw_over_image, 0.0, 1.01);
    v("min_centre_fill", min_centre_fill, 0.0, 1.0);
    v("require_rim", require_rim);
    v("max_tilt_deg", max_tilt_deg, 0.0, 90.0);
    v("max_coplanar_ring", max_coplanar_ring, 0.0, 1.0);
    v("ring_per_voxel", ring_per_voxel, 0.5, 20.0);
    v("rim_drop_per_noise", rim_drop_per_noise, 0.5, 50.0);
    v("rim_drop_per_voxel", rim_drop_per_voxel, 0.1, 50.0);
    v("rim_min_points", rim_min_points, 3, 72);
    v("rim_min_coverage", rim_min_coverage, 0.0, 1.0);
    v("rim_tolerance_per_voxel", rim_tolerance_per_voxel, 0.1, 20.0);
    v("rim_bias_per_voxel", rim_bias_per_voxel, -5.0, 5.0);
    v("prior_slope", prior_slope, 0.0, 10.0);
    v("prior_intercept", prior_intercept, -1.0, 1.0);
    v("prior_tolerance", prior_tolerance, 0.01, 1.0);
    v("rim_tolerance", rim_tolerance, 0.01, 1.0);
    v("mask_margin_px", mask_margin_px, 0.0, 500.0);
    v("outer_edge_ratio", outer_edge_ratio, 1.0, 2.0);
    v("clahe_clip", clahe_clip, 0.1, 40.0);
    v("canny_high", canny_high, 1.0, 500.0);
    v("accumulator", accumulator, 1.0, 500.0);
  }
};

/// The quality gate every cylinder fit passes before it may be picked.
struct QualityConfig {
  double min_inlier_ratio = 0.5;  ///< inliers / patch points: at least half the patch on the surface
  double min_arc_deg = 40;        ///< the visible arc of the section: less leaves the radius loose
  /// Not a cylinder when the patch's plane RMS < this x max(the fit's RMS, the cloud's noise):
  /// the curvature must stand out of the noise, whatever the sensor.
  double flat_ratio = 4.0;
  double max_rms_per_noise = 2.0;  ///< the fit's residual RMS at most this x the cloud's noise
  /// The inliers' normals cross the axis: median |normal . axis| at most this (a bottle's
  /// conical shoulder fitted as a cylinder has its normals tilted along the axis).
  double max_axial_normal = 0.06;
  /// The section's radius (fitted in each half of the inliers along the axis) changes by at
  /// most this per unit of length along it: a cylinder's does not; a cylinder fitted along a
  /// cone's slope (a bottle's shoulder) sees the cone's radius of curvature grow along it.
  double max_taper = 0.07;
  template <class V>
  void visit(V& v) {
    v("min_inlier_ratio", min_inlier_ratio, 0.0, 1.0);
    v("max_taper", max_taper, 0.0, 10.0);
    v("max_rms_per_noise", max_rms_per_noise, 0.1, 100.0);
    v("max_axial_normal", max_axial_normal, 0.0, 1.0);
    v("min_arc_deg", min_arc_deg, 0.0, 360.0);
    v("flat_ratio", flat_ratio, 0.0, 100.0);
  }
};

/// Cylinder pieces of one object: coaxial (axes within angle_deg, axis lines within
/// max(min_offset_m, offset_per_radius x radius)) and not farther apart along the axis than
/// max_gap_per_radius x the larger radius, or up to max_hidden_gap_per_radius when nothing was
/// seen through the gap where the object would be. Equal radii (within same_radius_ratio) are
/// one object split by an occluder: merged. A piece thinner than neck_ratio x the other is a
/// bottle's neck beside its body: not graspable (the grasp goes on the body).
struct CoaxialConfig {
  bool merge = true;
  double angle_deg = 5.0;
  double min_offset_m = 0.002;
  double offset_per_radius = 0.12;
  double max_gap_per_radius = 4.0;
  double max_hidden_gap_per_radius = 12.0;
  double same_radius_ratio = 0.1;
  double neck_ratio = 0.75;
  template <class V>
  void visit(V& v) {
    v("merge", merge);
    v("angle_deg", angle_deg, 0.0, 45.0);
    v("min_offset_m", min_offset_m, 0.0, 0.1);
    v("offset_per_radius", offset_per_radius, 0.0, 2.0);
    v("max_gap_per_radius", max_gap_per_radius, 0.0, 100.0);
    v("max_hidden_gap_per_radius", max_hidden_gap_per_radius, 0.0, 100.0);
    v("same_radius_ratio", same_radius_ratio, 0.0, 1.0);
    v("neck_ratio", neck_ratio, 0.0, 1.0);
  }
};

struct GraspabilityConfig {
  double cup_diameter_m = 0.016;
  double min_extent_factor = 1.0;  ///< patch extent must be >= factor * cup diameter
  template <class V>
  void visit(V& v) {
    v("cup_diameter_m", cup_diameter_m, 0.001, 0.5);
    v("min_extent_factor", min_extent_factor, 0.1, 10.0);
  }
};

struct DisturbanceConfig {
  int threshold = 25;        ///< grey-level difference that counts as changed
  int open_px = 2;           ///< morphological opening radius (removes noise)
  int dilate_px = 6;         ///< growth of the changed area
  int min_changed_px = 30;   ///< a patch counts as touched with this many changed pixels
  template <class V>
  void visit(V& v) {
    v("threshold", threshold, 1, 255);
    v("open_px", open_px, 0, 50);
    v("dilate_px", dilate_px, 0, 200);
    v("min_changed_px", min_changed_px, 1, 1000000);
  }
};

/// How "auto" scales follow the cloud: each is the configured value or, when the cloud is
/// sparser or noisier than that value suits, the measured spacing or noise times a factor.
struct ScaleRule {
  double voxel_per_spacing = 1.0;       ///< voxel >= this x the point spacing (finer holds nothing more)
  double voxel_per_noise = 2.5;         ///< voxel >= this x the noise (voxel centroids average it)
  double normal_radius_per_noise = 6;   ///< normal radius >= this x the noise (normals within a few degrees)
  double inlier_per_noise = 3;          ///< inlier threshold >= this x the noise
  double max_voxel_m = 0.01;            ///< never coarser than this
  template <class V>
  void visit(V& v) {
    v("voxel_per_spacing", voxel_per_spacing, 0.5, 20.0);
    v("voxel_per_noise", voxel_per_noise, 0.5, 20.0);
    v("normal_radius_per_noise", normal_radius_per_noise, 1.0, 50.0);
    v("inlier_per_noise", inlier_per_noise, 0.5, 20.0);
    v("max_voxel_m", max_voxel_m, 0.0005, 0.05);
  }
};

struct PerceptionConfig {
  CropConfig crop;
  /// "auto": voxel_m, normal_radius_m and estimator.inlier_m are the finest scales used, and
  /// grow with the cloud's measured point spacing and noise (scale_rule); "fixed": as given.
  std::string scale = "auto";
  ScaleRule scale_rule;
  double voxel_m = 0.002;
  OutlierConfig outliers;
  double normal_radius_m = 0.005;
  std::string region_profile = "general";  ///< pellets | general
  RegionConfig pellets{15.0, 0.04, 40, 200000, 0.15};
  RegionConfig general{20.0, 0.05, 60, 400000, 0.15};
  double planar_curvature_max = 0.004;  ///< patch PCA surface variation below this: planar
  EstimatorConfig estimator;
  TopFaceConfig top_face;
  QualityConfig quality;
  CoaxialConfig coaxial;
  GraspabilityConfig graspability;
  DisturbanceConfig disturbance;
  UncertaintyConfig uncertainty;

  const RegionConfig& region() const { return region_profile == "pellets" ? pellets : general; }

  template <class V>
  void visit(V& v) {
    v("crop", crop);
    v.choice("scale", scale, {"auto", "fixed"});
    v("scale_rule", scale_rule);
    v("voxel_m", voxel_m, 0.0001, 0.05);
    v("outliers", outliers);
    v("normal_radius_m", normal_radius_m, 0.0005, 0.1);
    v.choice("region_profile", region_profile, {"pellets", "general"});
    v("pellets", pellets);
    v("general", general);
    v("planar_curvature_max", planar_curvature_max, 0.0, 1.0);
    v("uncertainty", uncertainty);
    v("estimator", estimator);
    v("top_face", top_face);
    v("quality", quality);
    v("coaxial", coaxial);
    v("graspability", graspability);
    v("disturbance", disturbance);
  }
};

}  // namespace cell::perception
