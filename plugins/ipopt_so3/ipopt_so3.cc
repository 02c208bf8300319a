#include "ipopt_so3.h"

#include <lps/wmps_seed.h>

#include <lps/alignment.h>
#include <lps/solver_plugin.h>

#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <cstdio>


namespace lps {

bool IpoptSo3::Options::IsValid(std::string* error) const {
  if (!(tol > 0)) return *error = "tol must be > 0", false;
  if (max_iterations < 1) return *error = "max_iterations must be >= 1", false;
  if (!(collinear_sine > 0 && collinear_sine < 1)) return *error = "collinear_sine must be in (0, 1)", false;
  if (max_triples < 1 || max_triples > 8) return *error = "max_triples must be in [1, 8]", false;
  if (!(max_residual_rad > 0)) return *error = "max_residual_rad must be > 0", false;
  return true;
}

namespace {

using Ipopt::Index;
using Ipopt::Number;
using Vec12 = Eigen::Matrix<double, 12, 1>;
using Mat12 = Eigen::Matrix<double, 12, 12>;

// Row pairs (a, b) of R for the six constraints r_a . r_b - delta_ab = 0.
constexpr int kPairs[6][2] = {{0, 0}, {1, 1}, {2, 2}, {0, 1}, {0, 2}, {1, 2}};

// min x^T Q x + 2 q^T x + s  s.t. g(x) = 0, x = (R row-major, t).
class So3Nlp final : public Ipopt::TNLP {
 public:
  Mat12 Q = Mat12::Zero();
  Vec12 q = Vec12::Zero();
  double s = 0;
  Vec12 x0 = Vec12::Zero();
  Vec12 x = Vec12::Zero();
  Ipopt::SolverReturn status = Ipopt::INTERNAL_ERROR;
  bool finalized = false;

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag, IndexStyleEnum& style) override {
    n = 12;
    m = 6;
    nnz_jac_g = 3 * 3 + 3 * 6;
    nnz_h_lag = 12 * 13 / 2;
    style = C_STYLE;
    return true;
  }
  bool get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l, Number* g_u) override {
    for (Index i = 0; i < n; ++i) x_l[i] = -2e19, x_u[i] = 2e19;  // beyond nlp_*_bound_inf: free
    for (Index i = 0; i < m; ++i) g_l[i] = g_u[i] = 0;
    return true;
  }
  bool get_starting_point(Index n, bool init_x, Number* xs, bool init_z, Number*, Number*, Index, bool init_lambda,
                          Number*) override {
    if (init_z || init_lambda) return false;
    if (init_x)
      for (Index i = 0; i < n; ++i) xs[i] = x0[i];
    return true;
  }
  bool eval_f(Index, const Number* xs, bool, Number& f) override {
    const Eigen::Map<const Vec12> v(xs);
    f = v.dot(Q * v) + 2 * q.dot(v) + s;
    return true;
  }
  bool eval_grad_f(Index, const Number* xs, bool, Number* grad) override {
    const Eigen::Map<const Vec12> v(xs);
    Eigen::Map<Vec12> gm(grad);
    gm = 2 * (Q * v + q);
    return true;
  }
  bool eval_g(Index, const Number* xs, bool, Index, Number* g) override {
    for (int h = 0; h < 6; ++h) {
      const int a = kPairs[h][0], b = kPairs[h][1];
      double d = 0;
      for (int c = 0; c < 3; ++c) d += xs[3 * a + c] * xs[3 * b + c];
      g[h] = d - (a == b ? 1.0 : 0.0);
    }
    return true;
  }
  bool eval_jac_g(Index, const Number* xs, bool, Index, Index, Index* iRow, Index* jCol, Number* v) override {
    int k = 0;
    for (int h = 0; h < 6; ++h) {
      const int a = kPairs[h][0], b = kPairs[h][1];
      for (int c = 0; c < 3; ++c) {
        if (v) {
          if (a == b) {
            v[k++] = 2 * xs[3 * a + c];
          } else {
            v[k++] = xs[3 * b + c];  // d/dR(a,c)
            v[k++] = xs[3 * a + c];  // d/dR(b,c)
          }
        } else {
          iRow[k] = h, jCol[k] = 3 * a + c, ++k;
          if (a != b) iRow[k] = h, jCol[k] = 3 * b + c, ++k;
        }
      }
    }
    return true;
  }
  // Hessian of sigma f + sum lambda_h g_h, dense lower triangle (row >= col), row by row.
  bool eval_h(Index, const Number*, bool, Number sigma, Index, const Number* lambda, bool, Index, Index* iRow,
              Index* jCol, Number* v) override {
    if (!v) {
      int k = 0;
      for (int r = 0; r < 12; ++r)
        for (int c = 0; c <= r; ++c) iRow[k] = r, jCol[k] = c, ++k;
      return true;
    }
    Mat12 H = 2 * sigma * Q;
    for (int h = 0; h < 6; ++h) {
      const int a = kPairs[h][0], b = kPairs[h][1];
      for (int c = 0; c < 3; ++c) {
        if (a == b) {
          H(3 * a + c, 3 * a + c) += 2 * lambda[h];
        } else {
          H(3 * b + c, 3 * a + c) += lambda[h];  // lower triangle: 3b + c > 3a + c
        }
      }
    }
    int k = 0;
    for (int r = 0; r < 12; ++r)
      for (int c = 0; c <= r; ++c) v[k++] = H(r, c);
    return true;
  }
  void finalize_solution(Ipopt::SolverReturn st, Index n, const Number* xs, const Number*, const Number*, Index,
                         const Number*, const Number*, Number, const Ipopt::IpoptData*,
                         Ipopt::IpoptCalculatedQuantities*) override {
    status = st;
    for (Index i = 0; i < n; ++i) x[i] = xs[i];
    finalized = true;
  }
};

}  // namespace

struct IpoptSo3::Impl {
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app;
  Ipopt::SmartPtr<So3Nlp> nlp;
  bool first = true;
  bool ok = false;
};

IpoptSo3::IpoptSo3(const Options& o) : opt_(o), impl_(std::make_unique<Impl>()) {
  Impl& im = *impl_;
  im.app = IpoptApplicationFactory();
  im.nlp = new So3Nlp();
  auto& op = *im.app->Options();
  bool ok = true;
  ok &= op.SetIntegerValue("print_level", o.verbose ? 5 : 0);
  ok &= op.SetStringValue("sb", o.verbose ? "no" : "yes");
  ok &= op.SetStringValue("hessian_approximation", "exact");
  ok &= op.SetNumericValue("tol", o.tol);
  ok &= op.SetIntegerValue("max_iter", o.max_iterations);
  // Speed (measured: ~10 ms -> ~1.3 ms per solve on a loaded 2-core box):
  // MUMPS allocates (1 + mumps_mem_percent/100) x its estimate for every
  // factorisation and the default 1000% churns the heap (brk, page faults) on
  // an 18 x 18 KKT system; Ipopt raises it by itself if MUMPS ever runs short.
  // The least-squares estimate of the initial multipliers costs one more
  // factorisation; starting from lambda = 0 is right here (the multipliers of
  // the orthogonality constraints are of the order of the tiny residuals).
  ok &= op.SetIntegerValue("mumps_mem_percent", 1);
  ok &= op.SetNumericValue("constr_mult_init_max", 0.0);
  im.ok = ok && im.app->Initialize("") == Ipopt::Solve_Succeeded;
}

IpoptSo3::~IpoptSo3() = default;

std::unique_ptr<IpoptSo3> IpoptSo3::Create(const SolverOptions& so, std::string* error) {
  Options o;
  if (!so.Get("tol", &o.tol, error) || !so.Get("max_iterations", &o.max_iterations, error) ||
      !so.Get("verbose", &o.verbose, error) || !so.Get("collinear_sine", &o.collinear_sine, error) ||
      !so.Get("max_triples", &o.max_triples, error) || !so.Get("max_residual_rad", &o.max_residual_rad, error) ||
      !so.CheckAllUsed(error))
    return nullptr;
  std::string e;
  if (!o.IsValid(&e)) {
    *error = so.Describe("") + ": " + e;
    return nullptr;
  }
  auto s = std::make_unique<IpoptSo3>(o);
  if (!s->impl_->ok) {
    *error = so.Describe("") + ": Ipopt could not be initialised";
    return nullptr;
  }
  return s;
}

SolveStatus IpoptSo3::Solve(const SolveInput& in, SolveResult* out) {
  out->iterations = 0;
  out->candidates = 0;
  if (!ValidateInput(in, out)) return out->status;
  Impl& im = *impl_;
  if (!im.ok) {
    out->Fail(SolveStatus::INTERNAL_ERROR, "ipopt_so3: Ipopt was not initialised");
    return out->status;
  }
  const int n = std::min(in.num_obs, wmps::kMaxObs);
  if (n < 3) {
    char buf[120];
    std::snprintf(buf, sizeof buf, "ipopt_so3 needs 3 receivers, got %d", in.num_obs);
    out->Fail(SolveStatus::INSUFFICIENT_RECEIVERS, buf);
    return out->status;
  }
  wmps::SeedOptions so;
  so.collinear_sine = opt_.collinear_sine;
  so.max_triples = opt_.max_triples;
  wmps::Seed seed;
  if (!wmps::MakeSeed(in, n, so, "ipopt_so3", &seed, out)) return out->status;
  out->candidates = seed.candidates;

  // Objective: rows a = (n_x P^n, n_y P^n, n_z P^n, n), constant d_m.
  So3Nlp& nlp = *im.nlp;
  nlp.Q.setZero();
  nlp.q.setZero();
  nlp.s = 0;
  for (int i = 0; i < n; ++i) {
    const Vec3& L = in.obs[i].landmark;
    for (int m = 0; m < 2; ++m) {
      const Vec3 nm = RotatedNormal(in.calib->planes[m], in.obs[i].theta[m]);
      const double dm = in.calib->planes[m].d;
      Vec12 a;
      a << nm.x() * L, nm.y() * L, nm.z() * L, nm;
      nlp.Q.selfadjointView<Eigen::Lower>().rankUpdate(a);
      nlp.q += dm * a;
      nlp.s += dm * dm;
    }
  }
  nlp.Q = nlp.Q.selfadjointView<Eigen::Lower>();
  const Mat3 R0 = seed.pose.C.transpose();
  const Vec3 t0 = -R0 * seed.pose.T;
  for (int a = 0; a < 3; ++a) {
    for (int c = 0; c < 3; ++c) nlp.x0[3 * a + c] = R0(a, c);
    nlp.x0[9 + a] = t0[a];
  }
  nlp.finalized = false;
  const Ipopt::ApplicationReturnStatus st = im.first ? im.app->OptimizeTNLP(im.nlp) : im.app->ReOptimizeTNLP(im.nlp);
  im.first = false;
  if (Ipopt::SmartPtr<Ipopt::SolveStatistics> stats = im.app->Statistics(); Ipopt::IsValid(stats))
    out->iterations = stats->IterationCount();
  if (st != Ipopt::Solve_Succeeded || !nlp.finalized) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "ipopt_so3: Ipopt returned status %d after %d iterations", static_cast<int>(st),
                  out->iterations);
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
    if (st != Ipopt::Solve_Succeeded && st != Ipopt::Maximum_Iterations_Exceeded) im.first = true;  // rebuild next time
    return out->status;
  }
  Mat3 R;
  for (int a = 0; a < 3; ++a)
    for (int c = 0; c < 3; ++c) R(a, c) = nlp.x[3 * a + c];
  if (!R.allFinite() || !(R.determinant() > 0)) {
    char buf[120];
    std::snprintf(buf, sizeof buf, "ipopt_so3: the solution is not a proper rotation (det R = %.3g)", R.determinant());
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
    return out->status;
  }
  // C = R^T on SO(3); t re-solved for that R: min |A_R R + A_t t + d|^2 (the lower-right block of Q).
  const Mat3 C = ProjectToSO3(R.transpose());
  const Mat3 Rp = C.transpose();
  Eigen::Matrix<double, 9, 1> r9;
  for (int a = 0; a < 3; ++a)
    for (int c = 0; c < 3; ++c) r9[3 * a + c] = Rp(a, c);
  const Mat3 Qtt = nlp.Q.bottomRightCorner<3, 3>();
  const Vec3 rhs = -(nlp.Q.bottomLeftCorner<3, 9>() * r9 + nlp.q.tail<3>());
  Eigen::LDLT<Mat3> ldlt(Qtt);
  const Vec3 t = ldlt.solve(rhs);
  if (ldlt.info() != Eigen::Success || !t.allFinite()) {
    out->Fail(SolveStatus::INTERNAL_ERROR, "ipopt_so3: singular translation block");
    return out->status;
  }
  out->pose.C = C;
  out->pose.T = -C * t;
  out->status = SolveStatus::OK;
  out->message.clear();
  FinalizeResult(in, out);
  wmps::CheckResidual("ipopt_so3", opt_.max_residual_rad, out);
  return out->status;
}

}  // namespace lps

LPS_REGISTER_SOLVER(ipopt_so3,
                    "Ipopt with exact R^T R = I constraints and exact Hessian on the wMPS plane residuals (eq. 21, "
                    "24-25 with M -> inf)",
                    lps::IpoptSo3, .min_receivers = 3)
