#pragma once
// The swept-time field of one closing finger from one preshape (closing.h): over a grid
// in the palm frame, per cell a lower bound of the first s of the closing motion's first
// phase at which a moving link comes within stop_distance of some point of the cell. A
// sample of the object in a cell whose value exceeds s cannot have been touched before s,
// so one query over the object's samples gives where the finger may first touch, and
// which samples can matter there (pipeline/README.md, "Closing fingers").
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "graspmap/hands/hand_model.h"
#include "graspmap/hands/kinematics.h"
#include "graspmap/hands/link_field.h"

namespace graspmap::pipeline {

class SweptTimes {
 public:
  static constexpr std::uint16_t kNever = std::numeric_limits<std::uint16_t>::max();
  static constexpr int kBlock = 2;  // cells per block edge

  // A link of the finger that moves in the phase: its distance field, chain step and the
  // fastest any of its points moves per unit s.
  struct MovingLink {
    const hands::LinkDistanceField* field = nullptr;
    int step = -1;
    double rate = 0.0;
  };
  // The phase q(s) = q0 + s dq, s in [0, s_end]; cells of size h over `region` (palm
  // frame), which must hold every link point within reach of the path's balls. Only the
  // cells within `reach` of some of `centres` (a cover of the swept links) are computed.
  SweptTimes(const hands::Finger& finger, std::span<const MovingLink> links, const hands::FingerQ& q0,
             const hands::FingerQ& dq, double s_end, double stop_distance, double h, const Eigen::AlignedBox3d& region,
             std::span<const std::pair<Eigen::Vector3d, double>> balls);
  SweptTimes() = default;

  bool empty() const { return values_.empty(); }
  double s_end() const { return s_end_; }
  // s of a stored value (rounded down when stored, so a lower bound).
  double ToS(std::uint16_t q) const { return q == kNever ? std::numeric_limits<double>::infinity() : q * scale_; }
  // The value of the cell holding p_P (kNever outside the grid or never reached).
  std::uint16_t Cell(const Eigen::Vector3d& p_P) const;
  // The least value over the blocks that meet the box of the ball (c_P, r).
  std::uint16_t Ball(const Eigen::Vector3d& c_P, double r) const;
  std::size_t bytes() const { return values_.size() * 2 + block_.size() * 6; }

 private:
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();  // lower corner of cell (0, 0, 0)
  double h_ = 0.0, inv_h_ = 0.0, scale_ = 0.0, s_end_ = 0.0;
  Eigen::Vector3i nb_ = Eigen::Vector3i::Zero();  // blocks
  std::vector<std::int32_t> block_;        // per block: -1, or its first value / kBlock^3
  std::vector<std::uint16_t> block_min_;   // per block
  // Coarser minima: level l holds the least value of each 2^l x 2^l x 2^l blocks.
  struct Level {
    Eigen::Vector3i n = Eigen::Vector3i::Zero();
    std::vector<std::uint16_t> min;
  };
  std::vector<Level> levels_;  // level 0 is block_min_ itself
  std::vector<std::uint16_t> values_;
};

}  // namespace graspmap::pipeline
