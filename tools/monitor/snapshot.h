#pragma once
// Pictures of the cell from its telemetry: the camera view with detections, approach normals
// and picked / failed / skipped marks, and a top view of the segmented cloud.
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "common/config_types.h"
#include "telemetry_model.h"

namespace cell::monitor {

/// Marks drawn on the camera view (BGR).
struct MarkColors {
  static constexpr unsigned char kPicked[3] = {0, 200, 0};     ///< filled disc
  static constexpr unsigned char kFailed[3] = {0, 0, 230};     ///< X
  static constexpr unsigned char kPending[3] = {0, 220, 255};  ///< ring: graspable, not picked yet
  static constexpr unsigned char kSkipped[3] = {160, 160, 160};///< cross: not graspable
  static constexpr unsigned char kNormal[3] = {255, 255, 0};   ///< approach normal
  static constexpr unsigned char kEllipse[3] = {255, 0, 255};  ///< confidence ellipsoid outline
};

/// Project a point in B into the published view; false behind the camera.
bool projectToView(const View& v, const std::array<double, 3>& p_B, double& u, double& v_px);

/// Write camera.png (needs a view) and top.png (needs a cloud) into `dir`; returns what was
/// written. Throws std::runtime_error when neither can be drawn or a file cannot be written.
/// The confidence ellipsoids (level `level`) of the detections are drawn magnified
/// `ellipse_scale` times about their centre, so that millimetres show at camera scale.
/// The top view is turned as the camera sees the bin, with B's axes, a scale bar and, given
/// `bin`, the bin's inner and outer outline.
nlohmann::json writeSnapshot(const TelemetryModel& m, const std::string& dir, int top_width = 800, int top_height = 600,
                             double level = 0.95, double ellipse_scale = 10.0, const BinGeometry* bin = nullptr);

/// The same pictures as PNG (or, with `jpeg`, JPEG: a fifth of the work) bytes in memory
/// (`png["camera"]`, `png["top"]`, each when it can be drawn; only the one named by `only` when
/// it is not empty), with what writeSnapshot reports except the paths. Throws when none can be
/// drawn.
nlohmann::json renderSnapshot(const TelemetryModel& m, std::map<std::string, std::vector<uint8_t>>& png, int top_width = 800,
                              int top_height = 600, double level = 0.95, double ellipse_scale = 10.0, const BinGeometry* bin = nullptr,
                              const std::string& only = "", bool jpeg = false);

/// Outline (image points) of the ellipsoid of `cov` at `centre`, magnified `scale` times,
/// projected into the view: the convex hull of projected surface points.
std::vector<std::array<double, 2>> ellipsoidOutline(const View& v, const std::array<double, 3>& centre,
                                                    const std::array<double, 9>& cov, double level, double scale);

}  // namespace cell::monitor
