// ml_refine's native backend: the hit-angle problem on SO(3) x R^3 (x the
// yaw rate, x the velocity) solved by lps::TinyLm, the Levenberg-Marquardt
// loop of Ceres 2.1 on fixed-size matrices (core/include/lps/tiny_lm.h).
//
// Tangent (D = 6, 7 or 10 by mode): [r (3), dT (3)] + [dw_z] + [dv (3)], r
// the rotation vector of a left perturbation C0 -> Exp([r]x) C0, i.e. the
// quaternion update q -> q_r * q with q_r = (cos |r|/2, sin |r|/2 r/|r|).
// That is Ceres' EigenQuaternionManifold with its tangent delta = r / 2, so
// the steps and the convergence tests (which Ceres evaluates in the ambient
// coordinates x, y, z, w of the quaternion) are the same as the Ceres
// backend's. The robust loss acts on each receiver's 2-residual block
// s = |f|^2, cost 0.5 sum rho(s); Ceres' residual/Jacobian correction reduces
// to IRLS weights rho'(s) for Huber and Cauchy (rho'' <= 0), applied as such.
// The problem reports the cost's rounding noise (HitProblem::Evaluate), so
// TinyLm's noise-floor stop (loss none only) and polish apply.
#include "hit_model.h"

#include <lps/tiny_lm.h>

#include <ceres/manifold.h>

namespace lps::ml_refine {
namespace {

template <int D>
class HitProblem {
 public:
  static constexpr int kNumParameters = D;
  using Parameters = State;
  using VecD = Eigen::Matrix<double, D, 1>;
  static constexpr int kJet = 13;  // ambient q, p, w, v (automatic derivatives)

  HitProblem(const Context& ctx, const Slot* slots, int n, const MlRefine::Options& o)
      : ctx_(ctx), slots_(slots), n_(n), o_(o) {}

  // cost = 0.5 sum rho(|f_i|^2), H = sum rho'_i J_i^T J_i, g = sum rho'_i J_i^T f_i.
  // The cost's rounding noise: each residual is a difference of angles of
  // order pi, good to a few ulps (~4e-15 rad, ~4e-10 in units of sigma), so
  // the cost is uncertain by up to ~4e-15 / sigma x sum rho' |f|_1: ~1e-9 on
  // 2" data, where the optimum's basin is ~1e-9 deep 1e-7 m away from it.
  // Ceres cannot measure progress below that: its steps are accepted or
  // rejected by chance until a tolerance test fires, anywhere within
  // ~1e-8 - 1e-7 m of the optimum (measured between analytic and automatic
  // derivatives on noisy data). The gradient resolves the optimum far better
  // (TinyLmOptions::stop_at_noise_floor, max_polish_steps).
  bool Evaluate(const State& x, TinyLmEvaluation<D>* e) const {
    constexpr double kAngleRounding = 4e-15;  // rad
    e->cost = 0;
    double noise = 0;  // sum rho'_i |f_i|_1
    e->hessian.setZero();
    e->gradient.setZero();
    const Mat3 C = x.q.toRotationMatrix();
    Eigen::Matrix<double, 2, D> J;
    double f[2];
    for (int i = 0; i < n_; ++i) {
      if (o_.analytic) {
        Analytic(C, x, slots_[i], f, &J);
      } else {
        Automatic(x, slots_[i], f, &J);
      }
      const double s = f[0] * f[0] + f[1] * f[1];
      double rho, drho;
      EvalLoss(o_.loss, o_.loss_scale, s, &rho, &drho);
      e->cost += 0.5 * rho;
      noise += drho * (std::fabs(f[0]) + std::fabs(f[1]));
      const Eigen::Vector2d fv(f[0], f[1]);
      const Eigen::Matrix<double, 2, D> wJ = drho * J;
      e->hessian.noalias() += wJ.transpose().lazyProduct(J);
      e->gradient.noalias() += wJ.transpose() * fv;
    }
    e->cost_noise = kAngleRounding * ctx_.inv_sigma * noise;
    return std::isfinite(e->cost) && e->hessian.allFinite() && e->gradient.allFinite();
  }

  void Plus(const State& x, const VecD& d, State* out) const {
    *out = x;  // the blocks held constant
    out->q = QuaternionPlus(x.q, 0.5 * d.template head<3>());
    out->p = x.p + d.template segment<3>(3);
    if constexpr (kYawRate) out->w.z() = x.w.z() + d[6];
    if constexpr (kVelocity) out->v = x.v + d.template segment<3>(7);
  }
  // Norms over the ambient parameters Ceres optimises (the quaternion's
  // coefficients, T, and the w / v blocks when they are free).
  double Norm(const State& x) const {
    double s = x.q.coeffs().squaredNorm() + x.p.squaredNorm();
    if constexpr (kYawRate) s += x.w.squaredNorm();
    if constexpr (kVelocity) s += x.v.squaredNorm();
    return std::sqrt(s);
  }
  double Distance(const State& a, const State& b) const {
    double s = (a.q.coeffs() - b.q.coeffs()).squaredNorm() + (a.p - b.p).squaredNorm();
    if constexpr (kYawRate) s += (a.w - b.w).squaredNorm();
    if constexpr (kVelocity) s += (a.v - b.v).squaredNorm();
    return std::sqrt(s);
  }
  // Ceres: |x - Plus(x, -gradient)|_inf, the gradient in Ceres' tangent
  // (d cost / d delta = 2 d cost / d r for the quaternion).
  double GradientMaxNorm(const State& x, const VecD& g) const {
    const Eigen::Quaterniond qm = QuaternionPlus(x.q, -2.0 * g.template head<3>());
    double m = (x.q.coeffs() - qm.coeffs()).cwiseAbs().maxCoeff();
    m = std::max(m, g.template tail<D - 3>().cwiseAbs().maxCoeff());
    return m;
  }

 private:
  static constexpr bool kYawRate = D >= 7;
  static constexpr bool kVelocity = D >= 10;

  // Residuals of one receiver and their Jacobian in the tangent, from the
  // analytic derivatives (the same model as HitAnalytic, ceres_backend.h).
  void Analytic(const Mat3& C, const State& x, const Slot& sl, double* f, Eigen::Matrix<double, 2, D>* J) const {
    for (int m = 0; m < 2; ++m) {
      const double tm = sl.t[m];
      const Vec3 y = sl.L - x.p - x.v * tm;
      const Vec3 phi = -x.w * tm;  // y2 = Exp([phi]x) y
      const bool rotating = phi.squaredNorm() > 0;
      const so3::RodriguesCoeffs<double> co(phi);
      const Vec3 y2 = rotating ? so3::ExpRotate(phi, co, y) : y;
      const Vec3 pb = C.transpose() * y2;
      Vec3 grad;
      const double th = HitAngleAndGradient(ctx_.planes[m], pb, &grad);
      f[m] = WrapPi(sl.theta[m] - th) * ctx_.inv_sigma;
      // d f / d y2 (N axes): -C grad / sigma.
      const Vec3 u = -(C * grad) * ctx_.inv_sigma;
      const Vec3 ur = u.cross(y2);  // d f / d r: u^T [y2]x
      const Vec3 uy = rotating ? so3::ExpRotateInverse(phi, co, u) : u;  // d f / d y
      J->template block<1, 3>(m, 0) = ur.transpose();
      J->template block<1, 3>(m, 3) = -uy.transpose();
      if constexpr (kYawRate) {
        // d y2 / d w = t [y2]x J_l(phi): column z, J_l(phi) e_z = e_z + a2 phi x e_z + a3 phi x (phi x e_z).
        const Vec3 k = phi.cross(Vec3::UnitZ());
        const Vec3 jz = Vec3::UnitZ() + co.a2 * k + co.a3 * phi.cross(k);
        (*J)(m, 6) = tm * ur.dot(jz);
      }
      if constexpr (kVelocity) J->template block<1, 3>(m, 7) = -tm * uy.transpose();
    }
  }

  // The same from automatic derivatives of HitFunctor (ceres::Jet over the
  // ambient parameters, mapped to the tangent through the quaternion's Plus
  // Jacobian).
  void Automatic(const State& x, const Slot& sl, double* f, Eigen::Matrix<double, 2, D>* J) const {
    using Jet = ceres::Jet<double, kJet>;
    Jet q[4], p[3], w[3], v[3], res[2];
    for (int k = 0; k < 4; ++k) q[k] = Jet(x.q.coeffs()[k], k);
    for (int k = 0; k < 3; ++k) {
      p[k] = Jet(x.p[k], 4 + k);
      w[k] = Jet(x.w[k], 7 + k);
      v[k] = Jet(x.v[k], 10 + k);
    }
    HitFunctor{&ctx_, &sl}(q, p, w, v, res);
    Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P;
    quat_manifold_.PlusJacobian(x.q.coeffs().data(), P.data());
    for (int m = 0; m < 2; ++m) {
      f[m] = res[m].a;
      const auto& d = res[m].v;
      J->template block<1, 3>(m, 0) = 0.5 * d.template head<4>().transpose() * P;  // delta = r / 2
      J->template block<1, 3>(m, 3) = d.template segment<3>(4).transpose();
      if constexpr (kYawRate) (*J)(m, 6) = d[9];
      if constexpr (kVelocity) J->template block<1, 3>(m, 7) = d.template segment<3>(10).transpose();
    }
  }

  const Context& ctx_;
  const Slot* slots_;
  int n_;
  const MlRefine::Options& o_;
  ceres::EigenQuaternionManifold quat_manifold_;
};

template <int D>
RunSummary Run(const Context& ctx, const Slot* slots, int n, const MlRefine::Options& o, State* x) {
  TinyLmOptions lm;  // Ceres' constants (Solver::Options defaults) but for:
  lm.max_num_iterations = o.max_iterations;
  lm.function_tolerance = o.function_tolerance;
  lm.gradient_tolerance = o.gradient_tolerance;
  lm.parameter_tolerance = o.parameter_tolerance;
  // Noise-floor stop without a robust loss only: there the Gauss-Newton
  // model is the Hessian but for the residual-curvature term (measured
  // convergence ~50x per step), while the IRLS weights of huber / cauchy
  // overstate the curvature along an outlier (linear convergence, sometimes
  // slow), so a small IRLS step does not mean the optimum is near. Up to 3
  // polishing Gauss-Newton steps after convergence (Gauss-Newton converges
  // linearly on non-zero residuals, measured ~50x per step: the stationary
  // point to ~1e-12 m).
  lm.stop_at_noise_floor = o.loss == MlRefine::Loss::kNone;
  lm.max_polish_steps = 3;
  const TinyLmSummary s = TinyLm<HitProblem<D>>(lm).Solve(HitProblem<D>(ctx, slots, n, o), x);
  RunSummary r;
  r.termination = s.termination;
  r.final_cost = s.final_cost;
  r.iterations = s.iterations;
  r.message = s.message;
  return r;
}

}  // namespace

RunSummary SolveNative(Mode mode, const Context& ctx, const Slot* slots, int n, const MlRefine::Options& o, State* x) {
  switch (mode) {
    case Mode::kPose: return Run<6>(ctx, slots, n, o, x);
    case Mode::kYawRate: return Run<7>(ctx, slots, n, o, x);
    case Mode::kYawRateAndVelocity: break;
  }
  return Run<10>(ctx, slots, n, o, x);
}

}  // namespace lps::ml_refine
