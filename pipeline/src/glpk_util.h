#pragma once
// A GLPK problem used by one thread. GLPK keeps its environment and memory per thread: a
// problem must be freed by the thread that created it, so callers hold it thread_local
// (or on the stack), never in scratch that another thread may destroy. Terminal output
// is switched off in the thread that builds it.
#include <cmath>
#include <limits>

#include <glpk.h>

namespace graspmap::pipeline {

class GlpkProblem {
 public:
  GlpkProblem() {
    glp_term_out(GLP_OFF);
    lp_ = glp_create_prob();
    glp_init_smcp(&parm_);
    parm_.msg_lev = GLP_MSG_OFF;
    parm_.presolve = GLP_OFF;
  }
  ~GlpkProblem() {
    if (lp_) glp_delete_prob(lp_);
  }
  GlpkProblem(GlpkProblem&& o) noexcept : lp_(o.lp_), parm_(o.parm_) { o.lp_ = nullptr; }
  GlpkProblem& operator=(GlpkProblem&&) = delete;
  GlpkProblem(const GlpkProblem&) = delete;

  // An empty problem with the given size, keeping the allocation when the size matches.
  glp_prob* Reset(int rows, int cols) {
    glp_term_out(GLP_OFF);
    if (glp_get_num_rows(lp_) != rows || glp_get_num_cols(lp_) != cols) {
      glp_erase_prob(lp_);
      glp_add_rows(lp_, rows);
      glp_add_cols(lp_, cols);
    } else if (scaled_) {
      glp_unscale_prob(lp_);  // a fallback solve scaled the previous problem
    }
    scaled_ = false;
    return lp_;
  }

  static constexpr double kInfeasible = -std::numeric_limits<double>::infinity();
  static constexpr double kUnbounded = std::numeric_limits<double>::infinity();

  // Optimal objective; kInfeasible or kUnbounded; NaN if GLPK failed. Tries the primal
  // simplex on the unscaled problem first (our rows are already well scaled, and GLPK's
  // automatic scaling made some force-closure LPs fail in our cross-check), then the
  // dual simplex with scaling.
  double SolveSimplex() {
    // (A warm start from the previous problem's basis was measured slower: 26 vs 20 us.)
    for (int attempt = 1; attempt < 3; ++attempt) {
      if (attempt == 2) {
        glp_scale_prob(lp_, GLP_SF_AUTO);
        scaled_ = true;
      }
      parm_.meth = attempt < 2 ? GLP_PRIMAL : GLP_DUALP;
      glp_std_basis(lp_);
      if (glp_simplex(lp_, &parm_) != 0) continue;
      switch (glp_get_status(lp_)) {
        case GLP_OPT: return glp_get_obj_val(lp_);
        case GLP_NOFEAS:
        case GLP_INFEAS: return kInfeasible;
        case GLP_UNBND: return kUnbounded;
        default: break;
      }
    }
    return std::nan("");
  }
  glp_prob* get() { return lp_; }

 private:
  glp_prob* lp_ = nullptr;
  glp_smcp parm_{};
  bool scaled_ = false;
};

}  // namespace graspmap::pipeline
