// The published deterministic baseline: the axis is the principal direction of the patch
// (PCA), the centroid is the patch's point centroid, the approach normal its mean normal, and
// the object's radius and length are known from config (no radius estimate).
#include <Eigen/Eigenvalues>

#include "perception/cylinder.h"

namespace cell::perception {
namespace {

class DeterministicCylinder final : public CylinderEstimator {
 public:
  explicit DeterministicCylinder(const EstimatorConfig& cfg) : cfg_(cfg) {}
  const char* name() const override { return "deterministic"; }

  std::optional<CylinderFit> fit(const Cloud& patch) const override {
    if (patch.size() < 3) return std::nullopt;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : patch.xyz) mean += p.cast<double>();
    mean /= static_cast<double>(patch.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : patch.xyz) {
      const Eigen::Vector3d d = p.cast<double>() - mean;
      cov += d * d.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    CylinderFit f;
    f.axis = es.eigenvectors().col(2);
    Eigen::Vector3d n = Eigen::Vector3d::Zero();
    if (patch.normals.size() == patch.size()) {
      for (const auto& v : patch.normals)
        if (!std::isnan(v.x())) n += v.cast<double>();
    }
    if (n.norm() < 1e-9) n = es.eigenvectors().col(0);
    n -= n.dot(f.axis) * f.axis;
    f.approach_normal = n.normalized();
    f.radius = cfg_.known_radius_m;
    f.length = cfg_.known_length_m;
    f.centroid = mean;
    f.axis_point = mean - f.radius * f.approach_normal;
    f.inliers.resize(patch.size());
    for (std::size_t i = 0; i < patch.size(); ++i) f.inliers[i] = static_cast<int>(i);
    return f;
  }

 private:
  EstimatorConfig cfg_;
};

}  // namespace

std::unique_ptr<CylinderEstimator> makeDeterministicEstimator(const EstimatorConfig& cfg) {
  return std::make_unique<DeterministicCylinder>(cfg);
}

}  // namespace cell::perception
