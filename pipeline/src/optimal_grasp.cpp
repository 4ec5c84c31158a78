#include "graspmap/pipeline/optimal_grasp.h"

#include <cmath>
#include <limits>
#include <random>

#include "graspmap/core/error.h"
#include "graspmap/core/splitmix.h"
#include "ties.h"
#include "ring_support.h"

namespace graspmap::pipeline {

void Validate(const OptimalGraspParams& p, std::string_view where) {
  Require(p.max_iterations >= 1, "max_iterations = {} in {}; need >= 1", p.max_iterations, where);
  Require(p.patience >= 1, "patience = {} in {}; need >= 1", p.patience, where);
  Require(p.restarts >= 0, "restarts = {} in {}; need >= 0", p.restarts, where);
  Require(std::isfinite(p.tolerance) && p.tolerance >= 0.0, "tolerance = {} in {}; need >= 0", p.tolerance, where);
}

namespace {

void CheckRegions(std::span<const std::span<const FingerContact>> regions) {
  Require(!regions.empty() && static_cast<int>(regions.size()) <= kMaxContacts, "{} regions; need 1..{}",
          regions.size(), kMaxContacts);
  for (std::size_t i = 0; i < regions.size(); ++i)
    Require(!regions[i].empty(), "region {} is empty; every finger needs a candidate contact", i);
}

// A combination as one 64-bit key (mixed radix over region sizes, hashed when it overflows).
std::uint64_t Key(std::span<const int> choice, std::span<const std::span<const FingerContact>> regions) {
  std::uint64_t key = 0, radix = 1;
  bool overflow = false;
  for (std::size_t i = 0; i < choice.size(); ++i) {
    key += static_cast<std::uint64_t>(choice[i]) * radix;
    const std::uint64_t size = regions[i].size();
    if (radix > (~std::uint64_t{0}) / size) overflow = true;
    radix *= size;
  }
  if (!overflow) return key;
  std::uint64_t h = kSplitMixGamma;  // SplitMix64's finaliser over the indices
  for (const int c : choice) h = Mix64(h ^ (static_cast<std::uint64_t>(c) + kSplitMixGamma + (h << 6) + (h >> 2)));
  return h;
}

double Evaluate(std::span<const std::span<const FingerContact>> regions, std::span<const int> choice,
                const GraspParams& gp, const Wrench& d, const RayShootingParams& ray, OptimalGraspScratch& sc,
                OptimalGraspResult& out) {
  sc.grasp.resize(regions.size());
  for (std::size_t i = 0; i < regions.size(); ++i)
    sc.grasp[i] = regions[i][static_cast<std::size_t>(choice[i])];
  ShootRayTorqueLimited(sc.grasp, gp, d, ray, sc.ray, sc.trial);
  ++out.evaluations;
  const double t = sc.trial.status == RayStatus::kNotForceClosure ? 0.0 : sc.trial.t;
  if (ClearlyGreater(t, out.t)) {  // ties keep the grasp found first
    out.t = t;
    out.choice.assign(choice.begin(), choice.end());
    out.forces = sc.trial;
    out.status = RayStatus::kOk;
  }
  return t;
}

}  // namespace

void FindOptimalGrasp(std::span<const std::span<const FingerContact>> regions, const GraspParams& gp, const Wrench& d,
                      const RayShootingParams& ray, const OptimalGraspParams& params, OptimalGraspScratch& sc,
                      OptimalGraspResult& out) {
  CheckRegions(regions);
  const int n = static_cast<int>(regions.size());
  out = OptimalGraspResult{};
  out.choice.assign(static_cast<std::size_t>(n), 0);
  // Per-candidate matrices for eq. 3.35, once per call.
  std::size_t total = 0;
  for (const auto& r : regions) total += r.size();
  sc.G.resize(total);
  sc.JtG.resize(total);
  std::vector<std::size_t>& first = sc.first;
  first.resize(regions.size());
  {
    std::size_t k = 0;
    for (std::size_t i = 0; i < regions.size(); ++i) {
      first[i] = k;
      for (const auto& c : regions[i]) {
        sc.G[k] = GraspMatrix(c.contact, gp);
        sc.JtG[k] = TorquePerContactForce(c);
        ++k;
      }
    }
  }
  double combos = 1.0;
  for (const auto& r : regions) combos *= static_cast<double>(r.size());
  std::mt19937_64 rng(params.seed);
  auto random_choice = [&](std::vector<int>& c) {
    for (int i = 0; i < n; ++i)
      c[static_cast<std::size_t>(i)] =
          static_cast<int>(rng() % regions[static_cast<std::size_t>(i)].size());
  };
  sc.visited.clear();
  sc.next.assign(static_cast<std::size_t>(n), 0);
  std::vector<int>& current = sc.next;
  for (int start = 0; start <= params.restarts; ++start) {
    random_choice(current);  // line 1
    double d_global = 0.0;
    int stale = 0;
    for (int it = 0; it < params.max_iterations; ++it) {
      if (static_cast<double>(sc.visited.size()) >= combos) break;  // every grasp seen
      const double d_old = d_global;
      sc.visited.insert(Key(current, regions));  // line 5
      const double t = Evaluate(regions, current, gp, d, ray, sc, out);  // lines 6-8
      d_global = std::max(d_global, t);  // line 9
      // Line 10, eq. 3.35-3.36: per finger the candidate with the largest projection on u.
      const bool have_normal = sc.trial.status != RayStatus::kNotForceClosure;
      for (int i = 0; i < n && have_normal; ++i) {
        const auto& region = regions[static_cast<std::size_t>(i)];
        double best = -std::numeric_limits<double>::infinity();
        for (std::size_t p = 0; p < region.size(); ++p) {
          Eigen::Vector4d f;
          const std::size_t k = first[static_cast<std::size_t>(i)] + p;
          const double v = RingSupport(region[p], sc.G[k], sc.JtG[k], sc.trial.facet_normal, gp, ray, f);
          if (p == 0 || ClearlyGreater(v, best)) {  // ties go to the lower index
            best = v;
            current[static_cast<std::size_t>(i)] = static_cast<int>(p);
          }
        }
      }
      // Lines 11-12: a visited (or undefined) next grasp is replaced by a random one.
      if (!have_normal || sc.visited.count(Key(current, regions))) {
        for (int tries = 0; tries < 64; ++tries) {
          random_choice(current);
          if (!sc.visited.count(Key(current, regions))) break;
        }
      }
      // Line 14; until some grasp resists d at all, keep searching.
      if (d_global > 0.0 && std::abs(d_global - d_old) <= params.tolerance * d_global) {
        if (++stale >= params.patience) break;
      } else {
        stale = 0;
      }
    }
  }
}

void FindOptimalGraspBruteForce(std::span<const std::span<const FingerContact>> regions, const GraspParams& gp,
                                const Wrench& d, const RayShootingParams& ray, const OptimalGraspParams& params,
                                OptimalGraspScratch& sc, OptimalGraspResult& out) {
  CheckRegions(regions);
  double combos = 1.0;
  for (const auto& r : regions) combos *= static_cast<double>(r.size());
  Require(combos <= static_cast<double>(params.brute_force_limit),
          "brute force over {} combinations exceeds brute_force_limit = {}", combos, params.brute_force_limit);
  const int n = static_cast<int>(regions.size());
  out = OptimalGraspResult{};
  out.choice.assign(static_cast<std::size_t>(n), 0);
  std::vector<int> c(static_cast<std::size_t>(n), 0);
  while (true) {
    Evaluate(regions, c, gp, d, ray, sc, out);
    int i = 0;
    for (; i < n; ++i) {
      if (++c[static_cast<std::size_t>(i)] < static_cast<int>(regions[static_cast<std::size_t>(i)].size())) break;
      c[static_cast<std::size_t>(i)] = 0;
    }
    if (i == n) break;
  }
}

}  // namespace graspmap::pipeline
