// The published deterministic baseline: the axis is the principal direction of the patch
// (PCA), the centroid is the patch's point centroid, the approach normal its mean normal, and
// the object's radius and length are known from config (no radius estimate).
#include "perception/cylinder.h"
#include "perception/patch.h"

namespace cell::perception {
namespace {

class DeterministicCylinder final : public CylinderEstimator {
 public:
  explicit DeterministicCylinder(const EstimatorConfig& cfg) : cfg_(cfg) {}
  const char* name() const override { return "deterministic"; }

  std::optional<CylinderFit> fit(const Cloud& patch) const override {
    if (patch.size() < 3) return std::nullopt;
    const PatchPca pca = patchPca(patch);  // normal oriented like the point normals
    CylinderFit f;
    f.axis = pca.major;
    Eigen::Vector3d n = pca.normal - pca.normal.dot(f.axis) * f.axis;
    if (n.norm() < 1e-9) n = f.axis.unitOrthogonal();
    f.approach_normal = n.normalized();
    f.radius = cfg_.known_radius_m;
    f.length = cfg_.known_length_m;
    f.centroid = pca.mean;
    f.axis_point = pca.mean - f.radius * f.approach_normal;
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
