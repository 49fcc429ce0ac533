// Reference estimator for comparison only: PCL's SACSegmentationFromNormals with
// SACMODEL_CYLINDER. Both radius limits are set (PCL forwards them only as a pair). Its
// inlier test mixes metres and radians (normal distance weight), which is why it is slow to
// reach its adaptive stop; we keep its behaviour as shipped.
#include <pcl/ModelCoefficients.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/sac_segmentation.h>

#include "perception/cylinder.h"

namespace cell::perception {
namespace {

class PclCylinder final : public CylinderEstimator {
 public:
  explicit PclCylinder(const EstimatorConfig& cfg) : cfg_(cfg) {}
  const char* name() const override { return "pcl"; }

  std::optional<CylinderFit> fit(const Cloud& patch) const override {
    if (patch.size() < 6 || patch.normals.size() != patch.size()) return std::nullopt;
    pcl::PointCloud<pcl::PointXYZ>::Ptr pts(new pcl::PointCloud<pcl::PointXYZ>);
    pcl::PointCloud<pcl::Normal>::Ptr nrm(new pcl::PointCloud<pcl::Normal>);
    pts->reserve(patch.size());
    nrm->reserve(patch.size());
    for (std::size_t i = 0; i < patch.size(); ++i) {
      pts->push_back(pcl::PointXYZ(patch.xyz[i].x(), patch.xyz[i].y(), patch.xyz[i].z()));
      pcl::Normal n;
      n.normal_x = patch.normals[i].x();
      n.normal_y = patch.normals[i].y();
      n.normal_z = patch.normals[i].z();
      nrm->push_back(n);
    }
    pcl::SACSegmentationFromNormals<pcl::PointXYZ, pcl::Normal> seg;
    seg.setOptimizeCoefficients(true);
    seg.setModelType(pcl::SACMODEL_CYLINDER);
    seg.setMethodType(pcl::SAC_RANSAC);
    seg.setNormalDistanceWeight(0.1);
    seg.setMaxIterations(10000);
    seg.setProbability(0.99);
    seg.setDistanceThreshold(cfg_.inlier_m);
    seg.setRadiusLimits(cfg_.min_radius_m, cfg_.max_radius_m);
    seg.setInputCloud(pts);
    seg.setInputNormals(nrm);
    pcl::PointIndices inl;
    pcl::ModelCoefficients coef;
    seg.segment(inl, coef);
    if (coef.values.size() != 7 || inl.indices.size() < 6) return std::nullopt;
    CylinderFit f;
    f.axis_point = Eigen::Vector3d(coef.values[0], coef.values[1], coef.values[2]);
    f.axis = Eigen::Vector3d(coef.values[3], coef.values[4], coef.values[5]).normalized();
    f.radius = coef.values[6];
    // Same inlier definition as our estimators, so that the comparison is of models only.
    f.inliers = cylinderInliers(patch, f.axis_point, f.axis, f.radius, cfg_.inlier_m, cfg_.normal_deg);
    if (f.inliers.size() < 6) return std::nullopt;
    finishFit(patch, f);
    return f;
  }

 private:
  EstimatorConfig cfg_;
};

}  // namespace

std::unique_ptr<CylinderEstimator> makePclEstimator(const EstimatorConfig& cfg) {
  return std::make_unique<PclCylinder>(cfg);
}

}  // namespace cell::perception
