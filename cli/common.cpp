// Helpers every command shares: JSON output, number lists and poses from flags.
#include <cmath>
#include <iostream>
#include <sstream>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/server/engine.h"

namespace graspmap::cli {

void PrintJson(const nlohmann::json& j) { std::cout << j.dump(2) << "\n"; }

std::vector<double> ParseNumberList(const std::string& text, const std::string& flag) {
  std::vector<double> values;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double v = 0.0;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    while (used < item.size() && std::isspace(static_cast<unsigned char>(item[used]))) ++used;
    if (item.empty() || used != item.size() || !std::isfinite(v)) {
      Fail("{} = {}: item {} (\"{}\") is not a finite number", flag, text, values.size(), item);
    }
    values.push_back(v);
  }
  return values;
}

Eigen::Isometry3d ParsePose(const std::string& text, const std::string& flag) {
  std::string commas = text;
  for (char& c : commas)
    if (c == ' ' || c == '\t') c = ',';
  std::string cleaned;
  for (std::size_t i = 0; i < commas.size(); ++i)
    if (commas[i] != ',' || (!cleaned.empty() && cleaned.back() != ',')) cleaned += commas[i];
  while (!cleaned.empty() && cleaned.back() == ',') cleaned.pop_back();
  const auto v = ParseNumberList(cleaned, flag);
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  if (v.size() == 7) {
    Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);
    Require(q.norm() > 1e-9, "{} = {}: the quaternion (qw qx qy qz) is zero", flag, text);
    // As the server: a quaternion off unit length is refused, not silently normalised
    // (a norm of 2 is a typo, not a rotation); within the tolerance, rounding is.
    Require(std::abs(q.norm() - 1.0) <= server::kQuatTolerance,
            "{} = {}: the quaternion (qw qx qy qz) has norm {:.6g}; need a unit quaternion (within {})", flag, text, q.norm(),
            server::kQuatTolerance);
    X.linear() = q.normalized().toRotationMatrix();
    X.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
    return X;
  }
  Require(v.size() == 16, "{} = {}: {} numbers; need 7 (x y z qw qx qy qz) or 16 (4x4 row-major)", flag, text, v.size());
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = v[static_cast<std::size_t>(4 * r + c)];
  const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
  Require((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-6 && R.determinant() > 0 &&
              M.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1)),
          "{} = {}: the 4x4 matrix is not a rigid transform", flag, text);
  X.matrix() = M;
  return X;
}

}  // namespace graspmap::cli
