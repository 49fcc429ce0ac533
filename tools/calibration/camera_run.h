#pragma once
// cell-calibrate's camera procedure: images of a chessboard from planned flange poses, the
// intrinsics (OpenCV calibrateCamera), then T_E_C and the board's pose in B together
// (OpenCV calibrateRobotWorldHandEye as the start, refined by least squares over every
// corner's reprojection), with the reprojection error per image and the rejected images.
#include <atomic>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/camera_model.h"
#include "controller/cell_config.h"
#include "controller/cell_wait.h"
#include "controller/devices.h"

namespace cell::calib {

/// One image's corners (pixels, in the board's row-major order) with the flange pose.
struct BoardImage {
  Pose T_B_E = Pose::Identity();
  std::vector<Eigen::Vector2d> corners;
};

struct CameraCalibration {
  bool ok = false;
  std::string reason;
  CameraIntrinsics intrinsics;
  Pose T_E_C = Pose::Identity();
  Pose T_B_board = Pose::Identity();
  double rms_px = 0;                    ///< reprojection over all corners after the refinement
  /// 1-sigma of T_E_C, translation [m] and rotation [rad] about E's axes: a bootstrap of the
  /// whole solution (CameraSigmaModel), never below the corners' own.
  Eigen::Vector3d sigma_translation_m{0, 0, 0}, sigma_rotation_rad{0, 0, 0};
  /// The corners' own 1-sigma from the refinement's Jacobian (the noise from the residuals, the
  /// intrinsics taken as exact): what the image noise alone leaves, far below the real error.
  Eigen::Vector3d corner_sigma_translation_m{0, 0, 0}, corner_sigma_rotation_rad{0, 0, 0};
  std::vector<double> per_image_rms_px;
  int sigma_replicates = 0;  ///< bootstrap replicates that solved (under 2: the sigma is the corners' own)
};

/// How the 1-sigma of T_E_C is found: `replicates` solutions (each from the images made again:
/// the corners' own residuals with random signs, the flange off by the arm's repeatability
/// `robot_sigma_m`, 1 sigma per axis), seeded; under 2: the corners' own sigma only.
struct CameraSigmaModel {
  double robot_sigma_m = 0.0;
  int replicates = 200;
  uint64_t seed = 1;
};

/// Solve from images of a board of `cx` x `cy` inner corners `square` apart. `start` is the
/// config's intrinsics (its size and a guess).
CameraCalibration solveCamera(const std::vector<BoardImage>& images, int cx, int cy, double square, const CameraIntrinsics& start,
                              const CameraSigmaModel& sm = {});

struct CameraRun {
  bool ok = false;
  std::string error;
  CameraCalibration result;
  int views = 0;
  std::vector<std::string> rejected;   ///< images left out, each with its reason
  int64_t duration_ns = 0;
  nlohmann::json report() const;
};

/// Corners as found (a board's pattern is found either way round) turned to run from the first
/// to the last corner the way `first` -> `last` (where the config's frames put them) does: by
/// the direction, which an offset of the predicted board does not change.
void orientCorners(std::vector<Eigen::Vector2d>& corners, const Eigen::Vector2d& first, const Eigen::Vector2d& last);

/// The board's corners in an 8-bit grey image, refined to subpixel; empty when not found.
std::vector<Eigen::Vector2d> findBoard(const uint8_t* grey, int width, int height, int cx, int cy);

CameraRun calibrateCamera(const CellDevices& dev, const CellConfig& cfg, CellWait& wait, const std::atomic<bool>* stop = nullptr);

std::string cameraFragment(const CameraRun& run, const std::string& provenance);

}  // namespace cell::calib
