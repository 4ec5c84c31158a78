// The velocity mapping of the adaptive virtual fixture (thesis 4.3.2, eq. 4.15-4.19).
#include "graspmap/server/fixture.h"

#include <cmath>
#include <numbers>

#include "graspmap/core/error.h"
#include "graspmap/core/splitmix.h"

namespace graspmap::server {
namespace {

double Uniform(std::uint64_t& state) { return static_cast<double>(SplitMix64(state) >> 11) * 0x1.0p-53; }

}  // namespace

const char* ToString(Zone z) {
  switch (z) {
    case Zone::kOuter: return "outer";
    case Zone::kInterpolation: return "interpolation";
    case Zone::kBuffer: return "buffer";
    case Zone::kAutonomous: return "autonomous";
  }
  return "?";
}

void Validate(const FixtureParams& p) {
  Require(std::isfinite(p.d1) && p.d1 > 0.0, "fixture d1 = {}; need > 0 (MapInfo.d1)", p.d1);
  Require(std::isfinite(p.d2) && p.d2 >= 0.0, "fixture d2 = {}; need >= 0 (MapInfo.d2)", p.d2);
  Require(std::isfinite(p.d3) && p.d3 > 0.0, "fixture d3 = {}; need > 0 (at least the hand length)", p.d3);
  Require(std::isfinite(p.dt) && p.dt > 0.0 && p.dt <= 1.0, "fixture dt = {}; need 0 < dt <= 1 s", p.dt);
  Require(p.arrive_tolerance > 0.0, "fixture arrive_tolerance = {}; need > 0", p.arrive_tolerance);
  Require(p.improvement >= 0.0, "fixture improvement = {}; need >= 0", p.improvement);
  Require(p.drastic_turn_deg > 0.0 && p.drastic_turn_deg <= 180.0, "fixture drastic_turn_deg = {}; need 0..180",
          p.drastic_turn_deg);
}

FixtureState StartFixture(const FixtureParams& p, const Eigen::Quaterniond& q_init_W) {
  Validate(p);
  FixtureState s;
  s.q_init_W = q_init_W.normalized();
  s.rng = p.seed;
  return s;
}

void FixtureStep(const FixtureParams& p, const FixtureInput& in, FixtureState& s, FixtureOutput& out) {
  const Eigen::Vector3d to_object = in.p_obj_W - in.p_msr_W;
  out.d = to_object.norm();
  const double inner = p.d1 + p.d2;
  if (out.d <= p.d1) {
    out.zone = Zone::kAutonomous;
  } else if (out.d <= inner) {
    out.zone = Zone::kBuffer;
  } else if (out.d <= inner + p.d3) {
    out.zone = Zone::kInterpolation;
  } else {
    out.zone = Zone::kOuter;
  }
  static const double kEm1 = std::exp(-1.0);
  if (out.zone == Zone::kInterpolation) {
    const double x = (out.d - inner) / p.d3;  // 0 at the inner border, 1 at the outer
    out.alpha = (std::exp(-x) - kEm1) / (1.0 - kEm1);
    out.t = 1.0 - x;
  } else {
    out.alpha = out.zone == Zone::kOuter ? 0.0 : 1.0;
    out.t = out.zone == Zone::kOuter ? 0.0 : 1.0;
  }
  out.retracting = in.v_user_W.dot(to_object) < 0.0;
  out.at_target = false;
  const double speed = in.v_user_W.norm();
  if (!s.target.valid) {
    out.v_res_W = in.v_user_W;
    out.q_cmd_W = s.q_init_W;
  } else {
    const Eigen::Vector3d to_target = s.target.p_W - in.p_msr_W;
    const double gap = to_target.norm();
    out.at_target = gap <= p.arrive_tolerance;
    if (out.retracting) {
      out.v_res_W = in.v_user_W;  // the user withdraws: no autonomy
    } else if (out.at_target) {
      out.v_res_W.setZero();
    } else {
      const Eigen::Vector3d v_auto = speed * to_target / gap;              // eq. 4.16
      out.v_res_W = (1.0 - out.alpha) * in.v_user_W + out.alpha * v_auto;  // eq. 4.15
      // Never past the target within one step.
      if (out.alpha > 0.0 && out.v_res_W.norm() * p.dt > gap) out.v_res_W = to_target / p.dt;
    }
    out.q_cmd_W = s.q_init_W.slerp(out.t, s.target.q_W);  // eq. 4.19
  }
  if (out.retracting) out.alpha = 0.0;
  s.alpha = out.alpha;
  s.zone = out.zone;
  s.retracting = out.retracting;
}

bool OfferTarget(const FixtureParams& p, const FixtureTarget& offer, double current_lambda, const Eigen::Vector3d& v_user_W,
                 FixtureState& s) {
  if (!offer.valid || s.zone == Zone::kAutonomous || s.retracting) return false;
  const bool same = s.target.valid && offer.voxel == s.target.voxel && offer.orientation == s.target.orientation;
  bool take = !s.target.valid || s.zone == Zone::kOuter || same;
  if (!take) {
    const double now = current_lambda >= 0.0 ? current_lambda : s.target.lambda;
    const double n0 = s.v_at_change_W.norm(), n1 = v_user_W.norm();
    const bool turned = n0 > 0.0 && n1 > 0.0 &&
                        s.v_at_change_W.dot(v_user_W) < std::cos(p.drastic_turn_deg * std::numbers::pi / 180.0) * n0 * n1;
    take = offer.lambda > (1.0 + p.improvement) * now || turned || Uniform(s.rng) < 1.0 - s.alpha;
  }
  if (!take) return false;
  if (!same) s.v_at_change_W = v_user_W;
  s.target = offer;
  return true;
}

}  // namespace graspmap::server
