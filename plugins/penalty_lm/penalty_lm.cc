#include "penalty_lm.h"

#include <lps/wmps_seed.h>

#include <lps/alignment.h>
#include <lps/solver_plugin.h>

#include <ceres/ceres.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

namespace lps {

bool PenaltyLm::Options::IsValid(std::string* error) const {
  if (!(distance_penalty > 0)) return *error = "distance_penalty must be > 0", false;
  if (!(orthogonality_penalty > 0)) return *error = "orthogonality_penalty must be > 0", false;
  if (!(function_tolerance >= 0)) return *error = "function_tolerance must be >= 0", false;
  if (!(gradient_tolerance >= 0)) return *error = "gradient_tolerance must be >= 0", false;
  if (!(parameter_tolerance >= 0)) return *error = "parameter_tolerance must be >= 0", false;
  if (max_iterations < 1) return *error = "max_iterations must be >= 1", false;
  if (!(initial_trust_region_radius > 0)) return *error = "initial_trust_region_radius must be > 0", false;
  if (linear_solver != "dense_qr" && linear_solver != "dense_normal_cholesky")
    return *error = "linear_solver must be dense_qr or dense_normal_cholesky", false;
  if (!(collinear_sine > 0 && collinear_sine < 1)) return *error = "collinear_sine must be in (0, 1)", false;
  if (max_triples < 1 || max_triples > 8) return *error = "max_triples must be in [1, 8]", false;
  if (!(max_residual_rad > 0)) return *error = "max_residual_rad must be > 0", false;
  return true;
}

std::unique_ptr<PenaltyLm> PenaltyLm::Create(const SolverOptions& so, std::string* error) {
  Options o;
  if (!so.Get("distance_penalty", &o.distance_penalty, error) ||
      !so.Get("orthogonality_penalty", &o.orthogonality_penalty, error) ||
      !so.Get("function_tolerance", &o.function_tolerance, error) ||
      !so.Get("gradient_tolerance", &o.gradient_tolerance, error) ||
      !so.Get("parameter_tolerance", &o.parameter_tolerance, error) ||
      !so.Get("max_iterations", &o.max_iterations, error) ||
      !so.Get("initial_trust_region_radius", &o.initial_trust_region_radius, error) ||
      !so.GetChoice("linear_solver", {"dense_qr", "dense_normal_cholesky"}, &o.linear_solver, error) ||
      !so.Get("collinear_sine", &o.collinear_sine, error) || !so.Get("max_triples", &o.max_triples, error) ||
      !so.Get("max_residual_rad", &o.max_residual_rad, error) || !so.CheckAllUsed(error))
    return nullptr;
  std::string e;
  if (!o.IsValid(&e)) {
    *error = so.Describe("") + ": " + e;
    return nullptr;
  }
  return std::make_unique<PenaltyLm>(o);
}

namespace {

using wmps::kMaxObs;

// Data of one solve, read by the cost functions.
struct Data {
  int n = 0;
  Vec3 normal[kMaxObs][2];  // Rz(theta_mi) n_m
  double d[2] = {0, 0};
  double L[kMaxObs * (kMaxObs - 1) / 2];  // surveyed distances, pairs i < j in order
  Vec3 nav[kMaxObs];                       // P_i^n
  Vec3 body[kMaxObs];                      // P_i^b from stage (a)
  double sqrt_md = 1, sqrt_mo = 1;
};

// Stage (a), eq. 25: residuals [F_1i, F_2i]_i then sqrt(M_d) f_ij (i < j) over x = (P_1, ..., P_N).
class BodyCost final : public ceres::CostFunction {
 public:
  BodyCost(const Data* d, int n) : d_(d), n_(n) {
    set_num_residuals(2 * n + n * (n - 1) / 2);
    mutable_parameter_block_sizes()->push_back(3 * n);
  }
  bool Evaluate(double const* const* params, double* r, double** jac) const override {
    const double* x = params[0];
    const int n = n_, cols = 3 * n;
    double* J = jac && jac[0] ? jac[0] : nullptr;
    if (J) std::memset(J, 0, sizeof(double) * num_residuals() * cols);
    int k = 0;
    for (int i = 0; i < n; ++i) {
      const Eigen::Map<const Vec3> P(x + 3 * i);
      for (int m = 0; m < 2; ++m, ++k) {
        const Vec3& nm = d_->normal[i][m];
        r[k] = nm.dot(P) + d_->d[m];
        if (J) {
          double* row = J + k * cols + 3 * i;
          row[0] = nm.x(), row[1] = nm.y(), row[2] = nm.z();
        }
      }
    }
    int p = 0;
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j, ++k, ++p) {
        const Eigen::Map<const Vec3> Pi(x + 3 * i), Pj(x + 3 * j);
        const Vec3 dv = Pi - Pj;
        const double len = dv.norm();
        r[k] = d_->sqrt_md * (d_->L[p] - len);
        if (J) {
          if (!(len > 0)) return false;
          const Vec3 u = d_->sqrt_md * dv / len;
          double* row = J + k * cols;
          for (int c = 0; c < 3; ++c) row[3 * i + c] = -u[c], row[3 * j + c] = u[c];
        }
      }
    return true;
  }

 private:
  const Data* d_;
  int n_;
};

// Stage (b), eq. 23: residuals P_i^n - C P_i^b - T (3 per receiver) then
// sqrt(M_o) h_1..h_6 (eq. 22) over x = (C row-major r1..r9, T).
class AlignCost final : public ceres::CostFunction {
 public:
  AlignCost(const Data* d, int n) : d_(d), n_(n) {
    set_num_residuals(3 * n + 6);
    mutable_parameter_block_sizes()->push_back(12);
  }
  bool Evaluate(double const* const* params, double* r, double** jac) const override {
    const double* x = params[0];
    double* J = jac && jac[0] ? jac[0] : nullptr;
    if (J) std::memset(J, 0, sizeof(double) * num_residuals() * 12);
    int k = 0;
    for (int i = 0; i < n_; ++i) {
      const Vec3& b = d_->body[i];
      const Vec3& q = d_->nav[i];
      for (int a = 0; a < 3; ++a, ++k) {
        r[k] = q[a] - (x[3 * a] * b.x() + x[3 * a + 1] * b.y() + x[3 * a + 2] * b.z() + x[9 + a]);
        if (J) {
          double* row = J + k * 12;
          row[3 * a] = -b.x(), row[3 * a + 1] = -b.y(), row[3 * a + 2] = -b.z(), row[9 + a] = -1;
        }
      }
    }
    // Columns of C: c_j = (x[j], x[3 + j], x[6 + j]).
    static constexpr int kPairs[6][2] = {{0, 0}, {1, 1}, {2, 2}, {0, 1}, {0, 2}, {1, 2}};
    const double s = d_->sqrt_mo;
    for (int h = 0; h < 6; ++h, ++k) {
      const int a = kPairs[h][0], b = kPairs[h][1];
      double dot = 0;
      for (int row = 0; row < 3; ++row) dot += x[3 * row + a] * x[3 * row + b];
      r[k] = s * (dot - (a == b ? 1.0 : 0.0));
      if (J) {
        double* jr = J + k * 12;
        for (int row = 0; row < 3; ++row) {
          jr[3 * row + a] += s * x[3 * row + b];
          jr[3 * row + b] += s * x[3 * row + a];
        }
      }
    }
    return true;
  }

 private:
  const Data* d_;
  int n_;
};

const char* TerminationName(ceres::TerminationType t) { return ceres::TerminationTypeToString(t); }

}  // namespace

struct PenaltyLm::Impl {
  Data data;
  double xa[3 * kMaxObs];
  double xb[12];
  std::unique_ptr<ceres::Problem> pa, pb;
  int pa_n = -1, pb_n = -1;
  ceres::Solver::Options sopt;
  ceres::Solver::Summary summary;
};

PenaltyLm::PenaltyLm(const Options& o) : opt_(o), impl_(std::make_unique<Impl>()) {
  ceres::Solver::Options& s = impl_->sopt;
  s.minimizer_type = ceres::TRUST_REGION;
  s.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  s.linear_solver_type = o.linear_solver == "dense_normal_cholesky" ? ceres::DENSE_NORMAL_CHOLESKY : ceres::DENSE_QR;
  s.num_threads = 1;
  s.minimizer_progress_to_stdout = false;
  s.logging_type = ceres::SILENT;
  s.function_tolerance = o.function_tolerance;
  s.gradient_tolerance = o.gradient_tolerance;
  s.parameter_tolerance = o.parameter_tolerance;
  s.max_num_iterations = o.max_iterations;
  s.initial_trust_region_radius = o.initial_trust_region_radius;
  impl_->data.sqrt_md = std::sqrt(o.distance_penalty);
  impl_->data.sqrt_mo = std::sqrt(o.orthogonality_penalty);
}

PenaltyLm::~PenaltyLm() = default;

SolveStatus PenaltyLm::Solve(const SolveInput& in, SolveResult* out) {
  out->iterations = 0;
  out->candidates = 0;
  if (!ValidateInput(in, out)) return out->status;
  const int n = std::min(in.num_obs, kMaxObs);
  if (n < 3) {
    char buf[120];
    std::snprintf(buf, sizeof buf, "penalty_lm needs 3 receivers (wMPS eq. 25: N(N-1)/2 + 2N >= 3N), got %d",
                  in.num_obs);
    out->Fail(SolveStatus::INSUFFICIENT_RECEIVERS, buf);
    return out->status;
  }
  wmps::SeedOptions so;
  so.collinear_sine = opt_.collinear_sine;
  so.max_triples = opt_.max_triples;
  wmps::Seed seed;
  if (!wmps::MakeSeed(in, n, so, "penalty_lm", &seed, out)) return out->status;
  out->candidates = seed.candidates;
  // The ranges fitted to every inter-landmark distance along the exact lines
  // (eq. 29 over all receivers): the body points then satisfy the plane
  // constraints exactly and the distance constraints up to the noise, so LM
  // starts inside the narrow valley that a large M makes. If that fit does
  // not converge, the unrefined ranges are kept.
  {
    double saved[kMaxObs];
    std::copy(seed.range, seed.range + n, saved);
    int it = 0;
    if (!wmps::RefineRanges(in.obs, 20, 1e-10, &seed, &it)) std::copy(saved, saved + n, seed.range);
  }

  Impl& im = *impl_;
  Data& d = im.data;
  d.n = n;
  d.d[0] = in.calib->planes[0].d;
  d.d[1] = in.calib->planes[1].d;
  int p = 0;
  for (int i = 0; i < n; ++i) {
    for (int m = 0; m < 2; ++m) d.normal[i][m] = RotatedNormal(in.calib->planes[m], in.obs[i].theta[m]);
    d.nav[i] = in.obs[i].landmark;
    for (int j = i + 1; j < n; ++j) d.L[p++] = (in.obs[i].landmark - in.obs[j].landmark).norm();
    const Vec3 P0 = seed.lines[i].p + seed.range[i] * seed.lines[i].f;  // eq. 28 / 30
    for (int c = 0; c < 3; ++c) im.xa[3 * i + c] = P0[c];
  }

  // Stage (a): body coordinates, eq. 25.
  if (im.pa_n != n) {
    im.pa = std::make_unique<ceres::Problem>();
    im.pa->AddResidualBlock(new BodyCost(&d, n), nullptr, im.xa);
    im.pa_n = n;
  }
  ceres::Solve(im.sopt, im.pa.get(), &im.summary);
  out->iterations = static_cast<int>(im.summary.iterations.size()) - 1;
  if (im.summary.termination_type != ceres::CONVERGENCE) {
    char buf[240];
    std::snprintf(buf, sizeof buf, "penalty_lm stage (a) (body coordinates, eq. 25): Ceres %s after %d iterations: %s",
                  TerminationName(im.summary.termination_type), out->iterations, im.summary.message.c_str());
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
    return out->status;
  }
  for (int i = 0; i < n; ++i) d.body[i] = Vec3(im.xa[3 * i], im.xa[3 * i + 1], im.xa[3 * i + 2]);

  // Stage (b): alignment with the orthogonality penalty, eq. 23, from the seed pose.
  for (int a = 0; a < 3; ++a) {
    for (int c = 0; c < 3; ++c) im.xb[3 * a + c] = seed.pose.C(a, c);
    im.xb[9 + a] = seed.pose.T[a];
  }
  if (im.pb_n != n) {
    im.pb = std::make_unique<ceres::Problem>();
    im.pb->AddResidualBlock(new AlignCost(&d, n), nullptr, im.xb);
    im.pb_n = n;
  }
  ceres::Solve(im.sopt, im.pb.get(), &im.summary);
  const int itb = static_cast<int>(im.summary.iterations.size()) - 1;
  out->iterations += itb;
  if (im.summary.termination_type != ceres::CONVERGENCE) {
    char buf[240];
    std::snprintf(buf, sizeof buf, "penalty_lm stage (b) (alignment, eq. 23): Ceres %s after %d iterations: %s",
                  TerminationName(im.summary.termination_type), itb, im.summary.message.c_str());
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
    return out->status;
  }
  Mat3 Cb;
  for (int a = 0; a < 3; ++a)
    for (int c = 0; c < 3; ++c) Cb(a, c) = im.xb[3 * a + c];
  if (!Cb.allFinite() || !(Cb.determinant() > 0)) {
    out->Fail(SolveStatus::NOT_CONVERGED, "penalty_lm stage (b): the aligned C is not near a proper rotation");
    return out->status;
  }
  // Output: C projected onto SO(3), T re-solved for it.
  out->pose.C = ProjectToSO3(Cb);
  Vec3 t = Vec3::Zero();
  for (int i = 0; i < n; ++i) t += d.nav[i] - out->pose.C * d.body[i];
  out->pose.T = t / n;
  out->status = SolveStatus::OK;
  out->message.clear();
  FinalizeResult(in, out);
  wmps::CheckResidual("penalty_lm", opt_.max_residual_rad, out);
  return out->status;
}

}  // namespace lps

LPS_REGISTER_SOLVER(penalty_lm,
                    "Levenberg-Marquardt (Ceres) on plane residuals with distance and orthogonality penalties "
                    "(wMPS §III-B, eq. 21-25)",
                    lps::PenaltyLm, .min_receivers = 3)
