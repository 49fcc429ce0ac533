#include "calibration/camera_run.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>
#include <sstream>

#include "calibration/cell_motion.h"
#include "calibration/pose_text.h"
#include "common/rng.h"
#include "calibration/laser_calibration.h"
#include "controller/reachability.h"
#include "controller/transit.h"

namespace cell::calib {

namespace {

cv::Mat cameraMatrix(const CameraIntrinsics& k) {
  return (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
}

cv::Mat distCoeffs(const CameraIntrinsics& k) { return (cv::Mat_<double>(1, 5) << k.k1, k.k2, k.p1, k.p2, k.k3); }

/// A pose from a rotation (3x3 matrix or rotation vector) and a translation.
Pose poseOf(const cv::Mat& rot, const cv::Mat& tvec) {
  cv::Mat R = rot;
  if (rot.total() == 3) cv::Rodrigues(rot, R);
  Eigen::Matrix3d r;
  Eigen::Vector3d t;
  cv::cv2eigen(R, r);
  cv::cv2eigen(tvec.reshape(1, 3), t);
  Pose p = Pose::Identity();
  p.linear() = r;
  p.translation() = t;
  return p;
}

/// The board's corners `obj` as the camera sees them with the board at T_C_board.
void projectBoard(const std::vector<cv::Point3f>& obj, const Pose& T_C_board, const cv::Mat& K, const cv::Mat& D,
                  std::vector<cv::Point2f>& proj) {
  cv::Mat R, rvec, tvec;
  cv::eigen2cv(Eigen::Matrix3d(T_C_board.linear()), R);
  cv::Rodrigues(R, rvec);
  cv::eigen2cv(Eigen::Vector3d(T_C_board.translation()), tvec);
  cv::projectPoints(obj, rvec, tvec, K, D, proj);
}

/// Reprojection residuals of every corner of every image for T_E_C and T_B_board.
void reprojection(const std::vector<BoardImage>& images, const std::vector<cv::Point3f>& obj, const cv::Mat& K, const cv::Mat& D,
                  const Pose& T_E_C, const Pose& T_B_board, std::vector<double>& r) {
  r.clear();
  std::vector<cv::Point2f> proj;
  for (const BoardImage& im : images) {
    projectBoard(obj, (im.T_B_E * T_E_C).inverse() * T_B_board, K, D, proj);
    for (std::size_t i = 0; i < proj.size(); ++i) {
      r.push_back(proj[i].x - im.corners[i].x());
      r.push_back(proj[i].y - im.corners[i].y());
    }
  }
}

Pose stepPose(const Pose& p, const Eigen::Matrix<double, 6, 1>& d) {
  Pose q = p;
  q.linear() = expRotation(d.head<3>()) * p.linear();
  q.translation() += d.tail<3>();
  return q;
}


}  // namespace

void orientCorners(std::vector<Eigen::Vector2d>& corners, const Eigen::Vector2d& first, const Eigen::Vector2d& last) {
  if (corners.size() >= 2 && (corners.back() - corners.front()).dot(last - first) < 0) std::reverse(corners.begin(), corners.end());
}

std::vector<Eigen::Vector2d> findBoard(const uint8_t* grey, int width, int height, int cx, int cy) {
  const cv::Mat full(height, width, CV_8UC1, const_cast<uint8_t*>(grey));
  // Found on a quarter-size image (fast), refined on the full one.
  const int f = width > 1600 ? 4 : 1;
  cv::Mat small;
  if (f > 1) cv::resize(full, small, cv::Size(width / f, height / f), 0, 0, cv::INTER_AREA);
  else small = full;
  std::vector<cv::Point2f> c;
  if (!cv::findChessboardCorners(small, cv::Size(cx, cy), c, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE))
    return {};
  for (auto& p : c) p = (p + cv::Point2f(0.5f, 0.5f)) * static_cast<float>(f) - cv::Point2f(0.5f, 0.5f);
  cv::cornerSubPix(full, c, cv::Size(4 * f, 4 * f), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-4));
  std::vector<Eigen::Vector2d> out;
  for (const auto& p : c) out.emplace_back(p.x, p.y);
  return out;
}

/// One solution from these images: the intrinsics (calibrateCamera), the hand-eye start
/// (calibrateRobotWorldHandEye) and the least-squares refinement of T_E_C and T_B_board, with
/// the corners' own 1-sigma from the refinement's Jacobian.
static CameraCalibration solveOnce(const std::vector<BoardImage>& images, const std::vector<cv::Point3f>& obj, const CameraIntrinsics& start) {
  CameraCalibration out;
  std::vector<std::vector<cv::Point3f>> objs(images.size(), obj);
  std::vector<std::vector<cv::Point2f>> pts;
  for (const auto& im : images) {
    std::vector<cv::Point2f> p;
    for (const auto& c : im.corners) p.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()));
    pts.push_back(p);
  }
  cv::Mat K = cameraMatrix(start), D = distCoeffs(start);
  std::vector<cv::Mat> rvecs, tvecs;
  // k3 stays as given when it is 0 (a lens without it: fitting it to a board that does not fill
  // the corners bends the rest of the model).
  const int flags = cv::CALIB_USE_INTRINSIC_GUESS | (start.k3 == 0 ? cv::CALIB_FIX_K3 : 0);
  cv::calibrateCamera(objs, pts, cv::Size(start.width, start.height), K, D, rvecs, tvecs, flags,
                      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 200, 1e-12));
  out.intrinsics = start;
  out.intrinsics.fx = K.at<double>(0, 0);
  out.intrinsics.fy = K.at<double>(1, 1);
  out.intrinsics.cx = K.at<double>(0, 2);
  out.intrinsics.cy = K.at<double>(1, 2);
  out.intrinsics.k1 = D.at<double>(0);
  out.intrinsics.k2 = D.at<double>(1);
  out.intrinsics.p1 = D.at<double>(2);
  out.intrinsics.p2 = D.at<double>(3);
  out.intrinsics.k3 = D.at<double>(4);
  // The hand-eye start: the board fixed in B, the camera fixed on the flange.
  std::vector<cv::Mat> R_w2c, t_w2c, R_b2g, t_b2g;
  for (std::size_t i = 0; i < images.size(); ++i) {
    cv::Mat R;
    cv::Rodrigues(rvecs[i], R);
    R_w2c.push_back(R);
    t_w2c.push_back(tvecs[i]);
    const Pose T_E_B = images[i].T_B_E.inverse();
    cv::Mat Rb, tb;
    cv::eigen2cv(Eigen::Matrix3d(T_E_B.linear()), Rb);
    cv::eigen2cv(Eigen::Vector3d(T_E_B.translation()), tb);
    R_b2g.push_back(Rb);
    t_b2g.push_back(tb);
  }
  cv::Mat R_b2w, t_b2w, R_g2c, t_g2c;
  cv::calibrateRobotWorldHandEye(R_w2c, t_w2c, R_b2g, t_b2g, R_b2w, t_b2w, R_g2c, t_g2c);
  const Pose T_C_E = poseOf(R_g2c, t_g2c), T_board_B = poseOf(R_b2w, t_b2w);
  // Least squares over every corner's reprojection: T_E_C and T_B_board (Levenberg-Marquardt,
  // numerical Jacobian), the intrinsics as calibrated.
  Pose T_E_C = T_C_E.inverse(), T_B_board = T_board_B.inverse();
  std::vector<double> r, rp;
  reprojection(images, obj, K, D, T_E_C, T_B_board, r);
  auto cost = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x * x;
    return s;
  };
  double c = cost(r), lambda = 1e-3;
  using Vec12 = Eigen::Matrix<double, 12, 1>;
  Eigen::Matrix<double, 12, 12> H_last = Eigen::Matrix<double, 12, 12>::Zero();
  for (int it = 0; it < 30; ++it) {
    Eigen::MatrixXd J(static_cast<Eigen::Index>(r.size()), 12);
    for (int k = 0; k < 12; ++k) {
      Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
      const double h = k % 6 < 3 ? 1e-7 : 1e-7;
      d[k % 6] = h;
      reprojection(images, obj, K, D, k < 6 ? stepPose(T_E_C, d) : T_E_C, k < 6 ? T_B_board : stepPose(T_B_board, d), rp);
      for (std::size_t i = 0; i < r.size(); ++i) J(static_cast<Eigen::Index>(i), k) = (rp[i] - r[i]) / h;
    }
    const Eigen::Map<const Eigen::VectorXd> rv(r.data(), static_cast<Eigen::Index>(r.size()));
    const Eigen::Matrix<double, 12, 12> H = J.transpose() * J;
    H_last = H;
    const Vec12 g = J.transpose() * rv;
    bool accepted = false;
    for (int tries = 0; tries < 10 && !accepted; ++tries) {
      Eigen::Matrix<double, 12, 12> A = H;
      A.diagonal() += lambda * H.diagonal();
      const Vec12 d = A.ldlt().solve(-g);
      const Pose a = stepPose(T_E_C, d.head<6>()), b = stepPose(T_B_board, d.tail<6>());
      reprojection(images, obj, K, D, a, b, rp);
      const double cn = cost(rp);
      if (cn <= c) {
        T_E_C = a;
        T_B_board = b;
        r.swap(rp);
        accepted = c - cn > 1e-12 * c;
        c = cn;
        lambda = std::max(1e-9, lambda / 3);
        if (!accepted) break;
      } else {
        lambda *= 4;
      }
    }
    if (!accepted) break;
  }
  out.T_E_C = T_E_C;
  out.T_B_board = T_B_board;
  out.rms_px = std::sqrt(c / static_cast<double>(r.size() / 2));
  if (r.size() > 12) {
    const Eigen::Matrix<double, 12, 12> cov =
        (c / static_cast<double>(r.size() - 12)) * H_last.ldlt().solve(Eigen::Matrix<double, 12, 12>::Identity());
    out.corner_sigma_rotation_rad = cov.diagonal().head<3>().cwiseMax(0).cwiseSqrt();
    out.corner_sigma_translation_m = cov.diagonal().segment<3>(3).cwiseMax(0).cwiseSqrt();
  }
  const std::size_t n = obj.size();
  for (std::size_t i = 0; i < images.size(); ++i) {
    double s = 0;
    for (std::size_t k = 0; k < 2 * n; ++k) s += r[2 * n * i + k] * r[2 * n * i + k];
    out.per_image_rms_px.push_back(std::sqrt(s / static_cast<double>(n)));
  }
  out.ok = T_E_C.matrix().allFinite() && out.rms_px < 5.0;
  if (!out.ok) out.reason = "the hand-eye solution does not fit the images (" + std::to_string(out.rms_px) + " px RMS)";
  return out;
}

CameraCalibration solveCamera(const std::vector<BoardImage>& in, int cx, int cy, double square, const CameraIntrinsics& start,
                              const CameraSigmaModel& sm) {
  CameraCalibration out;
  // The config loader bounds the arm's repeatability; a caller through the API may not.
  if (!(sm.robot_sigma_m >= 0 && sm.robot_sigma_m <= 0.01)) {
    out.reason = "the arm's repeatability for the 1-sigma must be 0 to 0.01 m, not " + std::to_string(sm.robot_sigma_m);
    return out;
  }
  std::vector<BoardImage> images;
  for (const auto& im : in)
    if (static_cast<int>(im.corners.size()) == cx * cy) images.push_back(im);
  if (images.size() < 5) {
    out.reason = "the board was found in " + std::to_string(images.size()) + " images (need 5)";
    return out;
  }
  // The hand-eye problem needs the flange turned about at least two different axes between
  // images: a set of pure translations (or turns about one axis) leaves T_E_C undetermined.
  {
    std::vector<Eigen::Vector3d> axes;
    for (std::size_t i = 1; i < images.size(); ++i) {
      const Eigen::AngleAxisd d(images[0].T_B_E.linear().transpose() * images[i].T_B_E.linear());
      if (d.angle() > deg2rad(5)) axes.push_back(d.axis());
    }
    bool two = false;
    for (std::size_t i = 0; i < axes.size() && !two; ++i)
      for (std::size_t j = i + 1; j < axes.size() && !two; ++j) two = std::abs(axes[i].dot(axes[j])) < std::cos(deg2rad(15));
    if (!two) {
      out.reason = "the images' flange orientations do not determine T_E_C: the flange must turn by more than 5 deg about two "
                   "axes at least 15 deg apart between the images";
      return out;
    }
  }
  std::vector<cv::Point3f> obj;
  for (int j = 0; j < cy; ++j)
    for (int i = 0; i < cx; ++i) obj.emplace_back(static_cast<float>(i * square), static_cast<float>(j * square), 0.0f);
  out = solveOnce(images, obj, start);
  if (!out.ok) return out;
  // The 1-sigma of T_E_C: a bootstrap of the whole solution. The corners' own noise through the
  // refinement alone is far below the real error: the intrinsics' error goes with it, and each
  // image carries the arm's error at its pose, which the refinement cannot show in its
  // residuals. So each replicate makes every image again from the solution, with
  // - each corner's own residual (against that image's own board pose, which takes the arm's
  //   error out) with a random sign, scaled up by the degrees of freedom the fit took, and
  // - the flange moved by the arm's stated repeatability (1 sigma per axis),
  // and the whole solution, intrinsics first, is made again from it.
  if (sm.replicates < 2) {
    out.sigma_rotation_rad = out.corner_sigma_rotation_rad;
    out.sigma_translation_m = out.corner_sigma_translation_m;
    return out;
  }
  const cv::Mat K = cameraMatrix(out.intrinsics), D = distCoeffs(out.intrinsics);
  const std::size_t n = images.size();
  std::vector<std::vector<Eigen::Vector2d>> residual(n);
  std::vector<cv::Point2f> proj;
  for (std::size_t i = 0; i < n; ++i) {
    std::vector<cv::Point2f> seen;
    for (const auto& c : images[i].corners) seen.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()));
    cv::Mat rvec, tvec;
    // Where the image's own board pose cannot be solved, the residuals against the solution's
    // (they hold the arm's error too: a larger 1-sigma, not a smaller one).
    if (cv::solvePnP(obj, seen, K, D, rvec, tvec, false, cv::SOLVEPNP_ITERATIVE)) cv::projectPoints(obj, rvec, tvec, K, D, proj);
    else projectBoard(obj, (images[i].T_B_E * out.T_E_C).inverse() * out.T_B_board, K, D, proj);
    for (std::size_t k = 0; k < proj.size(); ++k) residual[i].emplace_back(seen[k].x - proj[k].x, seen[k].y - proj[k].y);
  }
  const double N = 2.0 * static_cast<double>(obj.size() * n), P = (start.k3 == 0 ? 8.0 : 9.0) + 6.0 * static_cast<double>(n);
  const double inflate = N > P ? std::sqrt(N / (N - P)) : 1.0;
  const double arm = sm.robot_sigma_m;
  Rng rng(sm.seed);
  std::vector<Eigen::Matrix<double, 6, 1>> d;
  for (int b = 0; b < sm.replicates; ++b) {
    std::vector<BoardImage> again = images;
    for (std::size_t i = 0; i < n; ++i) {
      Pose flange = images[i].T_B_E;
      flange.translation() += Eigen::Vector3d(rng.normal(0, arm), rng.normal(0, arm), rng.normal(0, arm));
      projectBoard(obj, (flange * out.T_E_C).inverse() * out.T_B_board, K, D, proj);
      for (std::size_t k = 0; k < proj.size(); ++k) {
        const double sx = rng.bernoulli(0.5) ? 1 : -1, sy = rng.bernoulli(0.5) ? 1 : -1;
        again[i].corners[k] = Eigen::Vector2d(proj[k].x + inflate * sx * residual[i][k].x(), proj[k].y + inflate * sy * residual[i][k].y());
      }
    }
    const CameraCalibration s = solveOnce(again, obj, start);
    if (!s.ok) continue;
    Eigen::Matrix<double, 6, 1> e;
    e.head<3>() = logRotation(s.T_E_C.linear() * out.T_E_C.linear().transpose());
    e.tail<3>() = s.T_E_C.translation() - out.T_E_C.translation();
    d.push_back(e);
  }
  out.sigma_replicates = static_cast<int>(d.size());
  if (d.size() >= 2) {
    Eigen::Matrix<double, 6, 1> mean = Eigen::Matrix<double, 6, 1>::Zero(), var = Eigen::Matrix<double, 6, 1>::Zero();
    for (const auto& e : d) mean += e;
    mean /= static_cast<double>(d.size());
    for (const auto& e : d) var += (e - mean).cwiseAbs2();
    var /= static_cast<double>(d.size() - 1);
    out.sigma_rotation_rad = var.head<3>().cwiseSqrt().cwiseMax(out.corner_sigma_rotation_rad);
    out.sigma_translation_m = var.tail<3>().cwiseSqrt().cwiseMax(out.corner_sigma_translation_m);
  } else {
    // Fewer than two replicates solved: the corners' own sigma, far too small, and said so.
    spdlog::warn("cell-calibrate: only {} of {} bootstrap replicates solved; T_E_C's 1-sigma is the corners' own (too small)",
                 d.size(), sm.replicates);
    out.sigma_rotation_rad = out.corner_sigma_rotation_rad;
    out.sigma_translation_m = out.corner_sigma_translation_m;
  }
  return out;
}

CameraRun calibrateCamera(const CellDevices& dev, const CellConfig& cfg, CellWait& wait, const std::atomic<bool>* stop) {
  CameraRun run;
  const CameraCalibrationConfig& cc = cfg.calibration.camera;
  CameraSigmaModel sm;
  sm.robot_sigma_m = cfg.perception.uncertainty.repeatability_m;
  sm.replicates = cc.bootstrap;
  if (!waitReady(*dev.robot, wait, cfg.controller.robot_timeout_ms, run.error)) return run;
  const Pose T_B_board0 = cc.board_pose.pose();
  const int nx = cc.corners[0], ny = cc.corners[1];
  const Eigen::Vector3d target = T_B_board0 * Eigen::Vector3d((nx - 1) * cc.square_m / 2, (ny - 1) * cc.square_m / 2, 0);
  const Pose T_E_C0 = cfg.frames.T_E_C.pose(), T_C_E0 = T_E_C0.inverse();
  const Eigen::Matrix3d R0 = rotationFromAbc(0, 0, kPi) * T_E_C0.linear();
  // Views: straight down at two spins, then rings of tilt with the spin turning from view to view.
  struct Spec {
    double tilt, az, spin, f;
  };
  std::vector<Spec> specs;
  const double f[3] = {1.0, 0.85, 1.15};
  specs.push_back({0, 0, 0, f[0]});
  specs.push_back({0, 0, 90, f[1]});
  for (double tilt : {cc.max_tilt_deg / 2, cc.max_tilt_deg})
    for (int a = 0; a < cc.azimuths; ++a)
      specs.push_back({tilt, 360.0 * a / cc.azimuths + (tilt < cc.max_tilt_deg ? 180.0 / cc.azimuths : 0), 20.0 * (a % 3) - 20.0,
                       f[specs.size() % 3]});
  auto viewPose = [&](const Spec& sp) {
    const double th = deg2rad(sp.tilt), ph = deg2rad(sp.az);
    const Eigen::Vector3d v(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), -std::cos(th));
    Pose T_B_C = Pose::Identity();
    T_B_C.linear() = Eigen::AngleAxisd(deg2rad(sp.spin), v).toRotationMatrix() *
                     Eigen::Quaterniond::FromTwoVectors(R0.col(2), v).toRotationMatrix() * R0;
    T_B_C.translation() = target - v * cc.distance_m * sp.f;
    return T_B_C * T_C_E0;
  };
  // The whole board with its margin square in the image by the config's frames, a twentieth of
  // the image inside its border (the frames may be off by a few millimetres and degrees), and
  // not behind a wall where it lies in the bin: the line of sight to each of its corners leaves the
  // bin through the opening, a wall's thickness inside the rim.
  const CameraModel model(cfg.camera.intrinsics.k);
  const Pose T_bin_B = cfg.bin.T_B_bin.pose().inverse();
  auto boardInView = [&](const Pose& T_B_E) {
    const Pose T_B_C = T_B_E * T_E_C0, T_C_board = T_B_C.inverse() * T_B_board0;
    const CameraIntrinsics& k = cfg.camera.intrinsics.k;
    const double mu = 0.05 * k.width, mv = 0.05 * k.height;
    const Eigen::Vector3d eye = T_bin_B * T_B_C.translation();
    for (int c = 0; c < 4; ++c) {
      const double u = c % 2 ? nx : -1, v = c / 2 ? ny : -1;
      const Eigen::Vector3d p_board(u * cc.square_m, v * cc.square_m, 0);
      const auto uv = model.project(T_C_board * p_board);
      if (!uv || uv->x() < mu || uv->y() < mv || uv->x() > k.width - mu || uv->y() > k.height - mv) return false;
      const Eigen::Vector3d p = T_bin_B * (T_B_board0 * p_board);
      const double h = cfg.bin.wall_height_m;
      const bool in_bin = std::abs(p.x()) < cfg.bin.inner_size_m[0] / 2 && std::abs(p.y()) < cfg.bin.inner_size_m[1] / 2;
      if (in_bin && p.z() < h && eye.z() > h) {
        const Eigen::Vector3d at = p + (eye - p) * ((h - p.z()) / (eye.z() - p.z()));
        const double t = cfg.bin.wall_thickness_m;
        if (std::abs(at.x()) > cfg.bin.inner_size_m[0] / 2 - t || std::abs(at.y()) > cfg.bin.inner_size_m[1] / 2 - t) return false;
      }
    }
    return true;
  };
  const Pose home = viewPose(specs.front());
  rsi::Joints q_home{};
  if (!reachHome(*dev.robot, cfg, home, "the pose above the board (calibration.camera.board_pose)", q_home, run.error)) return run;
  // A view the arm cannot take (reach, the wrist, a wall) or whose image would not hold the whole
  // board is replaced by the nearest that can: the spin turned, the distance changed, the view
  // moved round the ring, the tilt eased (in that order of preference); none of them: left out,
  // with the planned view's reason.
  std::vector<Pose> views;
  std::vector<std::size_t> view_no;  // the planned view's number (from 1) of each
  for (std::size_t i = 0; i < specs.size(); ++i) {
    std::string first_why;
    bool found = false;
    for (double ease : {0.0, 5.0, 10.0})
      for (double round : {0.0, 15.0, -15.0, 30.0, -30.0})
        for (double df : {0.0, -0.1, 0.1})
          for (double turn : {0.0, 30.0, -30.0, 60.0, -60.0, 90.0}) {
            if (found) break;
            Spec sp = specs[i];
            sp.tilt = std::max(0.0, sp.tilt - ease);
            sp.az += round;
            sp.f += df;
            sp.spin += turn;
            const Pose v = viewPose(sp);
            std::string why = pathProblem(*dev.robot, cfg, home, q_home, {v, home});
            if (why.empty() && !boardInView(v)) why = "the board would not be whole in the image";
            if (why.empty()) {
              views.push_back(v);
              view_no.push_back(i + 1);
              found = true;
              if (ease > 0 || round != 0 || df != 0 || turn != 0)
                spdlog::info("cell-calibrate: view {} taken at tilt {:.0f} deg, azimuth {:.0f} deg, spin {:+.0f} deg, distance x{:.2f} "
                             "instead ({})", i + 1, sp.tilt, sp.az, sp.spin, sp.f, first_why);
            } else if (first_why.empty()) {
              first_why = why;
            }
          }
    if (!found) run.rejected.push_back("view " + std::to_string(i + 1) + ": " + first_why);
  }
  if (!dev.camera || dev.camera->open() != DriverStatus::Ok || dev.camera->start() != DriverStatus::Ok) {
    run.error = "cannot start the camera" + (dev.camera ? ": " + dev.camera->lastError() : std::string());
    return run;
  }
  const int64_t t0 = wait.nowNs();
  std::vector<BoardImage> images;
  Image img;
  for (std::size_t i = 0; i < views.size(); ++i) {
    const Pose& v = views[i];
    // Through the pose above the board: the way checked (the last view's return, this one's way out).
    if (!moveTo(*dev.robot, wait, {home, v}, cc.move_speed_mps, cfg.controller.motion_timeout_s, stop, run.error)) return run;
    wait.sleepMs(100);  // the arm settles
    if (dev.camera->grab(img, cfg.camera.timeout_ms) != DriverStatus::Ok) {
      run.rejected.push_back("view " + std::to_string(view_no[i]) + ": no image (" + dev.camera->lastError() + ")");
      continue;
    }
    BoardImage b;
    b.T_B_E = dev.robot->state().actual;
    b.corners = findBoard(img.data.data(), img.width, img.height, nx, ny);
    if (b.corners.empty()) {
      run.rejected.push_back("view " + std::to_string(view_no[i]) + ": the board was not found in the image");
      continue;
    }
    // The board's corners run the way the config's frames say: a 180-degree turn of the pattern
    // is undone. The direction from the first corner to the last is compared, not where the
    // first one lies: the rough board pose may put it nearer to either end.
    const Pose T_C_board = (b.T_B_E * T_E_C0).inverse() * T_B_board0;
    const auto p0 = model.project(T_C_board * Eigen::Vector3d::Zero());
    const auto p1 = model.project(T_C_board * Eigen::Vector3d((nx - 1) * cc.square_m, (ny - 1) * cc.square_m, 0));
    if (p0 && p1) orientCorners(b.corners, *p0, *p1);
    images.push_back(std::move(b));
    ++run.views;
  }
  if (!moveTo(*dev.robot, wait, {home}, cc.move_speed_mps, cfg.controller.motion_timeout_s, stop, run.error)) return run;
  run.result = solveCamera(images, nx, ny, cc.square_m, cfg.camera.intrinsics.k, sm);
  // Images that do not fit: left out, and the rest solved again.
  if (run.result.ok) {
    std::vector<double> e = run.result.per_image_rms_px;
    std::nth_element(e.begin(), e.begin() + static_cast<std::ptrdiff_t>(e.size() / 2), e.end());
    const double limit = std::max(cc.max_rms_px, 3 * e[e.size() / 2]);
    std::vector<BoardImage> kept;
    for (std::size_t i = 0; i < images.size(); ++i) {
      if (run.result.per_image_rms_px[i] <= limit) kept.push_back(images[i]);
      else run.rejected.push_back("image " + std::to_string(i + 1) + ": " + std::to_string(run.result.per_image_rms_px[i]) + " px RMS");
    }
    if (kept.size() < images.size()) run.result = solveCamera(kept, nx, ny, cc.square_m, cfg.camera.intrinsics.k, sm);
  }
  run.duration_ns = wait.nowNs() - t0;
  if (!run.result.ok) {
    run.error = run.result.reason;
    return run;
  }
  run.ok = true;
  return run;
}

nlohmann::json CameraRun::report() const {
  nlohmann::json j;
  j["ok"] = ok;
  if (!ok) j["error"] = error;
  j["images"] = views;
  j["rejected"] = rejected;
  j["duration_s"] = static_cast<double>(duration_ns) * 1e-9;
  if (result.ok) {
    const CameraIntrinsics& k = result.intrinsics;
    j["intrinsics"] = {{"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy}, {"k1", k.k1}, {"k2", k.k2}, {"p1", k.p1}, {"p2", k.p2}, {"k3", k.k3}};
    j["T_E_C"] = poseJson(result.T_E_C);
    j["reprojection_rms_px"] = result.rms_px;
    j["sigma_translation_mm"] = {result.sigma_translation_m.x() * 1e3, result.sigma_translation_m.y() * 1e3, result.sigma_translation_m.z() * 1e3};
    j["sigma_rotation_deg"] = {rad2deg(result.sigma_rotation_rad.x()), rad2deg(result.sigma_rotation_rad.y()), rad2deg(result.sigma_rotation_rad.z())};
    j["per_image_rms_px"] = result.per_image_rms_px;
    j["sigma_replicates"] = result.sigma_replicates;  // bootstrap replicates that solved (under 2: the corners' own sigma)
  }
  return j;
}

namespace {
double rms3(const Eigen::Vector3d& v) { return std::sqrt(v.squaredNorm() / 3); }
}  // namespace

std::string cameraFragment(const CameraRun& run, const std::string& provenance) {
  const CameraCalibration& r = run.result;
  const CameraIntrinsics& k = r.intrinsics;
  std::ostringstream y;
  y.precision(10);
  y << "# " << provenance << "\n"
    << "# " << run.views << " images, reprojection " << r.rms_px << " px RMS\n"
    << "frames:\n"
    << "  T_E_C: " << poseYaml(r.T_E_C) << "\n"
    << "perception:\n"
    << "  uncertainty:   # the bootstrap's 1-sigma of T_E_C (RMS over the axes)\n"
    << "    camera_translation_sigma_m: " << rms3(r.sigma_translation_m) << "\n"
    << "    camera_rotation_sigma_deg: " << rad2deg(rms3(r.sigma_rotation_rad)) << "\n"
    << "camera:\n"
    << "  intrinsics: {width: " << k.width << ", height: " << k.height << ", fx: " << k.fx << ", fy: " << k.fy << ", cx: " << k.cx
    << ", cy: " << k.cy << ", k1: " << k.k1 << ", k2: " << k.k2 << ", p1: " << k.p1 << ", p2: " << k.p2 << ", k3: " << k.k3 << "}\n";
  return y.str();
}

}  // namespace cell::calib
