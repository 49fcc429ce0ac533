#include "bench/pcl_reference_pipeline.h"

#include <pcl/features/normal_3d.h>
#include <pcl/filters/crop_box.h>
#include <pcl/filters/extract_indices.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/ModelCoefficients.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/region_growing.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <chrono>

namespace cell::bench {

ReferenceResult runPclReference(const perception::OrganizedCloud& scan, const BinGeometry& bin,
                                const perception::PerceptionConfig& cfg) {
  ReferenceResult r;
  auto t = std::chrono::steady_clock::now();
  auto lap = [&](const char* name) {
    const auto now = std::chrono::steady_clock::now();
    r.stages_ms.emplace_back(name, std::chrono::duration<double, std::milli>(now - t).count());
    t = now;
  };
  pcl::PointCloud<pcl::PointXYZ>::Ptr raw(new pcl::PointCloud<pcl::PointXYZ>);
  raw->width = static_cast<uint32_t>(scan.cols);
  raw->height = static_cast<uint32_t>(scan.rows);
  raw->is_dense = false;
  raw->points.resize(scan.xyz.size());
  for (std::size_t i = 0; i < scan.xyz.size(); ++i) raw->points[i] = pcl::PointXYZ(scan.xyz[i].x(), scan.xyz[i].y(), scan.xyz[i].z());
  lap("convert");
  pcl::PointCloud<pcl::PointXYZ>::Ptr cropped(new pcl::PointCloud<pcl::PointXYZ>);
  pcl::CropBox<pcl::PointXYZ> crop;
  const float hx = static_cast<float>(bin.inner_size_m[0] / 2 - cfg.crop.wall_margin_m);
  const float hy = static_cast<float>(bin.inner_size_m[1] / 2 - cfg.crop.wall_margin_m);
  crop.setMin(Eigen::Vector4f(-hx, -hy, static_cast<float>(cfg.crop.floor_margin_m), 1));
  crop.setMax(Eigen::Vector4f(hx, hy, static_cast<float>(2 * bin.wall_height_m), 1));
  crop.setTransform(bin.T_B_bin.pose().inverse().cast<float>());
  crop.setInputCloud(raw);
  crop.filter(*cropped);
  lap("crop");
  pcl::PointCloud<pcl::PointXYZ>::Ptr vox(new pcl::PointCloud<pcl::PointXYZ>);
  pcl::VoxelGrid<pcl::PointXYZ> vg;
  const float leaf = static_cast<float>(cfg.voxel_m);
  vg.setLeafSize(leaf, leaf, leaf);
  vg.setInputCloud(cropped);
  vg.filter(*vox);
  lap("voxel");
  pcl::PointCloud<pcl::PointXYZ>::Ptr clean(new pcl::PointCloud<pcl::PointXYZ>);
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setMeanK(cfg.outliers.k);
  sor.setStddevMulThresh(cfg.outliers.std_mul);
  sor.setInputCloud(vox);
  sor.filter(*clean);
  lap("outliers");
  pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
  pcl::PointCloud<pcl::Normal>::Ptr normals(new pcl::PointCloud<pcl::Normal>);
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
  ne.setSearchMethod(tree);
  ne.setInputCloud(clean);
  ne.setRadiusSearch(cfg.normal_radius_m);
  const Eigen::Vector3d vp = bin.T_B_bin.pose() * Eigen::Vector3d(0, 0, 1);
  ne.setViewPoint(static_cast<float>(vp.x()), static_cast<float>(vp.y()), static_cast<float>(vp.z()));
  ne.compute(*normals);
  lap("normals");
  pcl::RegionGrowing<pcl::PointXYZ, pcl::Normal> rg;
  const auto& rc = cfg.region();
  rg.setMinClusterSize(rc.min_size);
  rg.setMaxClusterSize(rc.max_size);
  rg.setSearchMethod(tree);
  rg.setNumberOfNeighbours(30);
  rg.setInputCloud(clean);
  rg.setInputNormals(normals);
  rg.setSmoothnessThreshold(static_cast<float>(rc.angle_deg / 180.0 * M_PI));
  rg.setCurvatureThreshold(static_cast<float>(rc.curvature));
  std::vector<pcl::PointIndices> clusters;
  rg.extract(clusters);
  r.clusters = static_cast<int>(clusters.size());
  lap("regions");
  for (const auto& c : clusters) {
    pcl::PointIndices::Ptr idx(new pcl::PointIndices(c));
    pcl::SACSegmentationFromNormals<pcl::PointXYZ, pcl::Normal> seg;
    seg.setOptimizeCoefficients(true);
    seg.setModelType(pcl::SACMODEL_CYLINDER);
    seg.setMethodType(pcl::SAC_RANSAC);
    seg.setNormalDistanceWeight(0.1);
    seg.setMaxIterations(10000);  // as in bench-fit: PCL at p = 0.99 and up to 10,000 iterations
    seg.setProbability(0.99);
    seg.setDistanceThreshold(cfg.estimator.inlier_m);
    seg.setRadiusLimits(cfg.estimator.min_radius_m, cfg.estimator.max_radius_m);
    seg.setInputCloud(clean);
    seg.setInputNormals(normals);
    seg.setIndices(idx);
    pcl::PointIndices inl;
    pcl::ModelCoefficients coef;
    seg.segment(inl, coef);
    if (coef.values.size() == 7) ++r.cylinders;
  }
  lap("fit");
  return r;
}

}  // namespace cell::bench
