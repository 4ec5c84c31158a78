// Does storing several poses per workspace voxel find more contacts? For fixed hand poses
// around an object, counts the shell points that pass the reachability check of 3.5.2
// (tip centre c = p - r n in a reachable voxel, and angle(n, pad axis) <= min(2 atan(mu),
// pad half-angle)) using only the first stored pose of each voxel, and using any of them.
//
//   measure_voxel_poses HAND OBJECT [--poses N] [--mu 0.5] [--max-poses K]
//
// Hand poses: palm positions uniform in the object's box grown by the hand's reach, with
// the approach axis along one of 62 latitude/longitude directions and a random roll
// (seed 1), kept only when at least one finger reaches a point positionally.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <random>
#include <string>

#include <Eigen/Geometry>

#include "graspmap/core/paths.h"
#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/workspace.h"
#include "graspmap/objects/object_model.h"

using namespace graspmap;

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s HAND OBJECT [--poses N] [--mu MU] [--max-poses K]\n", argv[0]);
    return 2;
  }
  int wanted = 2000;
  double mu = 0.5;
  hands::WorkspaceParams wp;
  for (int i = 3; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--poses") wanted = std::atoi(argv[i + 1]);
    else if (flag == "--mu") mu = std::atof(argv[i + 1]);
    else if (flag == "--max-poses") wp.max_poses_per_voxel = std::atoi(argv[i + 1]);
  }
  const auto hand = hands::LoadHand(hands::ResolveHandPath(argv[1]));
  const auto object = objects::LoadObject(objects::ParseObjectSpec(argv[2]));
  const auto cached = hands::LoadOrBuildWorkspace(hand, wp, CacheDir());
  const auto& ws = cached.workspace;
  const auto& shell = object.shell();
  const int nf = static_cast<int>(hand.fingers().size());

  // Reach of the hand: farthest reachable tip centre from the palm origin.
  double reach = 0.0;
  for (const auto& f : ws.fingers)
    for (int c = 0; c < f.num_reachable(); ++c) reach = std::max(reach, f.CellCenter(c).norm());
  Eigen::AlignedBox3d box = object.bbox_O();
  box.min().array() -= reach;
  box.max().array() += reach;

  std::vector<Eigen::Vector3d> dirs;  // 5 x 12 + 2, as in the map's k_z = 62
  dirs.emplace_back(0, 0, 1);
  for (int i = 1; i <= 5; ++i)
    for (int j = 0; j < 12; ++j) {
      const double th = std::numbers::pi * i / 6.0, ph = 2 * std::numbers::pi * j / 12.0;
      dirs.emplace_back(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
    }
  dirs.emplace_back(0, 0, -1);

  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  long long pos_total = 0, dir_first = 0, dir_any = 0;
  int poses = 0, tries = 0, grasp2_first = 0, grasp2_any = 0, grasp3_first = 0, grasp3_any = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (poses < wanted && tries < 200 * wanted) {
    ++tries;
    const Eigen::Vector3d p_OP = box.min() + (box.max() - box.min()).cwiseProduct(
                                                 Eigen::Vector3d(u01(rng), u01(rng), u01(rng)));
    const Eigen::Vector3d& u = dirs[rng() % dirs.size()];
    const double roll = 2 * std::numbers::pi * u01(rng);
    const Eigen::Matrix3d R_align =
        Eigen::Quaterniond::FromTwoVectors(hand.approach_axis_P(), u).toRotationMatrix();
    const Eigen::Matrix3d R_OP = Eigen::AngleAxisd(roll, u).toRotationMatrix() * R_align;
    const Eigen::Matrix3d R_PO = R_OP.transpose();
    long long pos = 0;
    int fingers_first = 0, fingers_any = 0;
    std::vector<long long> first(nf, 0), any(nf, 0);
    for (int f = 0; f < nf; ++f) {
      const auto& finger = hand.fingers()[f];
      const double cos_lim = std::cos(std::min(2 * std::atan(mu), finger.pad_half_angle));
      for (std::size_t k = 0; k < shell.size(); ++k) {
        const Eigen::Vector3d c_O = shell.p_O[k] - finger.radius * shell.n_O[k];
        const int cell = ws.fingers[f].FindCell(R_PO * (c_O - p_OP));
        if (cell < 0) continue;
        ++pos;
        const Eigen::Vector3f n_P = (R_PO * shell.n_O[k]).cast<float>();
        bool ok_any = false;
        for (int j = 0; j < ws.fingers[f].NumPoses(cell); ++j) {
          const Eigen::Vector3f a = ws.fingers[f].ExactPoseAxis(finger, cell, j);
          if (n_P.dot(a) >= cos_lim) {
            if (j == 0) ++first[f];
            ok_any = true;
            break;
          }
        }
        if (ok_any) ++any[f];
      }
      fingers_first += first[f] > 0;
      fingers_any += any[f] > 0;
    }
    if (pos == 0) continue;
    ++poses;
    pos_total += pos;
    for (int f = 0; f < nf; ++f) dir_first += first[f], dir_any += any[f];
    grasp2_first += fingers_first >= 2;
    grasp2_any += fingers_any >= 2;
    grasp3_first += fingers_first >= 3;
    grasp3_any += fingers_any >= 3;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("hand %s, object %s (%zu points), mu %.2f, max_poses_per_voxel %d, %d poses\n",
              argv[1], argv[2], shell.size(), mu, wp.max_poses_per_voxel, poses);
  std::printf("positionally reachable (finger, point) pairs: %lld\n", pos_total);
  std::printf("directional, first pose only: %lld (%.1f %%)\n", dir_first, 100.0 * dir_first / pos_total);
  std::printf("directional, any stored pose: %lld (%.1f %%), ratio %.3f\n", dir_any,
              100.0 * dir_any / pos_total, static_cast<double>(dir_any) / dir_first);
  std::printf("poses with >= 2 fingers reaching: first %d, any %d (ratio %.3f)\n", grasp2_first,
              grasp2_any, static_cast<double>(grasp2_any) / grasp2_first);
  std::printf("poses with >= 3 fingers reaching: first %d, any %d (ratio %.3f)\n", grasp3_first,
              grasp3_any, static_cast<double>(grasp3_any) / grasp3_first);
  std::printf("workspace: %zu poses in %d voxels (%.2f per voxel, finger 0), %.1f MB; scan %.2f s\n",
              ws.fingers[0].num_poses(), ws.fingers[0].num_reachable(),
              static_cast<double>(ws.fingers[0].num_poses()) / ws.fingers[0].num_reachable(),
              ws.bytes() / 1e6, secs);
  return 0;
}
