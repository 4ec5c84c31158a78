#pragma once
// Shared by bench/measure_planner.cpp and tools/ab_reachability/ab.cpp: the grasp-ready
// palm poses of the planner benchmarks, and small helpers.
#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "graspmap/objects/object_model.h"

namespace graspmap::bench {

inline std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) out.push_back(item);
  return out;
}

inline double MedianMs(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return 1e3 * v[v.size() / 2];
}

// Object `spec` (as the CLI's --object) with about n shell points: the point spacing
// scaled from the 3 mm default by sqrt(N at 3 mm / n).
inline objects::ObjectModel ObjectWithAbout(const std::string& spec, double n) {
  const auto source = objects::ParseObjectSpec(spec);
  const double n_at_3mm = static_cast<double>(objects::LoadObject(source).shell().size());
  objects::ObjectParams op;
  op.point_spacing = 0.003 * std::sqrt(n_at_3mm / n);
  return objects::LoadObject(source, op);
}

// The object's CM 4.5-5.5 cm palmar and 18-20 cm out from the palm, between thumb and
// fingers, the object turned at random. Returns X_OP.
inline Eigen::Isometry3d GraspReadyPose(const objects::ObjectModel& object, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<double> g;
  const Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  Eigen::Isometry3d X_PO = Eigen::Isometry3d::Identity();
  X_PO.linear() = q.normalized().toRotationMatrix();
  const Eigen::Vector3d cm_P(0.045 + 0.01 * u01(rng), 0.01 * (u01(rng) - 0.5), 0.18 + 0.02 * u01(rng));
  X_PO.translation() = cm_P - X_PO.linear() * object.mass().com_O;
  return X_PO.inverse();
}

}  // namespace graspmap::bench
