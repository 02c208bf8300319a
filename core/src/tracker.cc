#include <lps/model.h>
#include <lps/so3.h>
#include <lps/tracker.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <mutex>

namespace lps {

namespace {

// Inverse standard normal CDF by bisection (set-up only).
double NormalQuantile(double p) {
  double lo = -40, hi = 40;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (0.5 * std::erfc(-mid / std::sqrt(2.0)) < p)
      lo = mid;
    else
      hi = mid;
  }
  return 0.5 * (lo + hi);
}

// Regularised upper incomplete gamma Q(a, x) (series / continued fraction).
double GammaQ(double a, double x) {
  if (x <= 0) return 1.0;
  const double lg = -x + a * std::log(x) - std::lgamma(a);
  if (x < a + 1) {
    double sum = 1.0 / a, term = sum;
    for (int n = 1; n < 1000; ++n) {
      term *= x / (a + n);
      sum += term;
      if (std::fabs(term) < std::fabs(sum) * 1e-16) break;
    }
    return 1.0 - sum * std::exp(lg);
  }
  double b = x + 1 - a, c = 1e300, d = 1 / b, h = d;
  for (int i = 1; i < 1000; ++i) {
    const double an = -i * (i - a);
    b += 2;
    d = an * d + b;
    if (std::fabs(d) < 1e-300) d = 1e-300;
    c = b + an / c;
    if (std::fabs(c) < 1e-300) c = 1e-300;
    d = 1 / d;
    const double del = d * c;
    h *= del;
    if (std::fabs(del - 1) < 1e-16) break;
  }
  return std::exp(lg) * h;
}

// Predicted hit angle of plane `pl` at body point pb (the formula of
// HitResiduals); false when out of the fan's reach.
inline bool PredictHit(const Plane& pl, const Vec3& pb, double* th) {
  const double A = pl.n.x() * pb.x() + pl.n.y() * pb.y();
  const double B = pl.n.x() * pb.y() - pl.n.y() * pb.x();
  const double rho2 = A * A + B * B;
  const double k = pl.n.z() * pb.z() + pl.d;
  if (!(k * k < rho2)) return false;
  const double s = std::sqrt(rho2 - k * k);
  *th = std::atan2(-B * k - A * s, -A * k + B * s);
  return true;
}

}  // namespace

bool TrackerOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(q_lin_jerk > 0 && std::isfinite(q_lin_jerk))) return fail("q_lin_jerk must be > 0");
  if (!(q_ang_jerk > 0 && std::isfinite(q_ang_jerk))) return fail("q_ang_jerk must be > 0");
  if (!(gate_probability > 0.5 && gate_probability < 1)) return fail("gate_probability must be in (0.5, 1)");
  if (!(nis_probability > 0.5 && nis_probability < 1)) return fail("nis_probability must be in (0.5, 1)");
  if (!(soft_nis_probability > 0.5 && soft_nis_probability <= nis_probability))
    return fail("soft_nis_probability must be in (0.5, nis_probability]");
  if (!(manoeuvre_inflation >= 1 && std::isfinite(manoeuvre_inflation)))
    return fail("manoeuvre_inflation must be >= 1");
  if (!(max_gap_s > 0 && std::isfinite(max_gap_s))) return fail("max_gap_s must be > 0");
  if (!(gyro_sigma > 0 && std::isfinite(gyro_sigma))) return fail("gyro_sigma must be > 0");
  if (!(max_position_sigma_m > 0)) return fail("max_position_sigma_m must be > 0");
  if (!(max_rotation_sigma_rad > 0)) return fail("max_rotation_sigma_rad must be > 0");
  if (min_ok_hits < 1) return fail("min_ok_hits must be >= 1");
  if (min_track_revolutions < 1) return fail("min_track_revolutions must be >= 1");
  if (!(accel_step_sigma > 0 && std::isfinite(accel_step_sigma))) return fail("accel_step_sigma must be > 0");
  if (!(ang_accel_step_sigma > 0 && std::isfinite(ang_accel_step_sigma)))
    return fail("ang_accel_step_sigma must be > 0");
  if (!(manoeuvre_prior > 0 && manoeuvre_prior <= 0.5)) return fail("manoeuvre_prior must be in (0, 0.5]");
  if (manoeuvre_min_gated < 1) return fail("manoeuvre_min_gated must be >= 1");
  if (!(lost_fraction > 0 && lost_fraction <= 1)) return fail("lost_fraction must be in (0, 1]");
  if (lost_min_hits < 1) return fail("lost_min_hits must be >= 1");
  if (lost_unexplained_revolutions < 1) return fail("lost_unexplained_revolutions must be >= 1");
  if (iterations < 1 || iterations > 50) return fail("iterations must be in [1, 50]");
  if (init_iterations < 1 || init_iterations > 100) return fail("init_iterations must be in [1, 100]");
  const double s[] = {init_position_sigma_m, init_rotation_sigma_rad, init_velocity_sigma,
                      init_rate_sigma,       init_accel_sigma,        init_ang_accel_sigma};
  for (double x : s)
    if (!(x > 0 && std::isfinite(x))) return fail("init_*_sigma must be > 0");
  return true;
}

double Tracker::ChiSquareQuantile(int k, double p) {
  // Bisection on the upper tail Q(k/2, x/2) = 1 - p (set-up only).
  double lo = 0, hi = k + 50.0 * std::sqrt(2.0 * k) + 100;
  for (int i = 0; i < 100 && hi - lo > 1e-10 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (GammaQ(0.5 * k, 0.5 * mid) > 1 - p)
      lo = mid;
    else
      hi = mid;
  }
  return 0.5 * (lo + hi);
}

Tracker::State BoxPlus(const Tracker::State& x, const Tracker::Vec18& d) {
  Tracker::State y;
  y.p = x.p + d.segment<3>(0);
  y.C = so3::Exp(d.segment<3>(3)) * x.C;
  y.v = x.v + d.segment<3>(6);
  y.w = x.w + d.segment<3>(9);
  y.a = x.a + d.segment<3>(12);
  y.alpha = x.alpha + d.segment<3>(15);
  return y;
}

// chi-square quantiles at p for 0..128 degrees of freedom (0 at 0): 256
// bisections of GammaQ took 2.4 ms per Tracker (Release), i.e. two trackers
// per transmitter (the node's twin) at every start and reload; computed once
// per probability and process.
std::vector<double> Tracker::QuantileTable(double p) {
  static std::mutex m;
  static std::vector<std::pair<double, std::vector<double>>> cache;
  std::lock_guard<std::mutex> l(m);
  for (const auto& [q, t] : cache)
    if (q == p) return t;
  std::vector<double> t(129, 0.0);
  for (int k = 1; k < 129; ++k) t[k] = ChiSquareQuantile(k, p);
  if (cache.size() < 64) cache.emplace_back(p, t);
  return t;
}

Tracker::Tracker(const TrackerOptions& o) : opt_(o) {
  const double zg = NormalQuantile(0.5 * (1 + std::clamp(opt_.gate_probability, 0.51, 1 - 1e-15)));
  gate_chi2_ = zg * zg;
  opt_.nis_probability = std::clamp(opt_.nis_probability, 0.51, 1 - 1e-15);
  // Thresholds for the revolution NIS by degrees of freedom.
  nis_threshold_ = QuantileTable(opt_.nis_probability);
  soft_threshold_ = QuantileTable(std::clamp(opt_.soft_nis_probability, 0.51, 1 - 1e-15));
  opt_.iterations = std::clamp(opt_.iterations, 1, 50);
  opt_.init_iterations = std::clamp(opt_.init_iterations, 1, 100);
  hits_.resize(kYoungRevolutions * 128);
  young_.resize(kYoungRevolutions * 128);
  why_.reserve(256);
  const double pm = std::clamp(opt_.manoeuvre_prior, 1e-12, 0.5);
  manoeuvre_penalty_ = 2.0 * std::log((1 - pm) / pm);
}

bool Tracker::NeedsSeed(double t) const {
  if (!initialized_) return true;
  const double dt = t - t_;
  return !(dt > 0 && dt < opt_.max_gap_s);
}

void Tracker::Predict(double dt, double q_scale, State* x, Mat18* P) const {
  const Vec3 phi = x->w * dt + x->alpha * (0.5 * dt * dt);
  const Mat3 R = so3::Exp(phi);
  const Mat3 Jl = so3::LeftJacobian(phi);
  Mat18 F = Mat18::Identity();
  const Mat3 I = Mat3::Identity();
  // Translation: p' = p + v dt + a dt^2/2, v' = v + a dt.
  F.block<3, 3>(0, 6) = dt * I;
  F.block<3, 3>(0, 12) = 0.5 * dt * dt * I;
  F.block<3, 3>(6, 12) = dt * I;
  // Rotation: dr' = R dr + J_l (dt dw + dt^2/2 dalpha), w' = w + alpha dt.
  F.block<3, 3>(3, 3) = R;
  F.block<3, 3>(3, 9) = dt * Jl;
  F.block<3, 3>(3, 15) = 0.5 * dt * dt * Jl;
  F.block<3, 3>(9, 15) = dt * I;

  x->p += x->v * dt + x->a * (0.5 * dt * dt);
  x->v += x->a * dt;
  x->C = R * x->C;
  x->w += x->alpha * dt;

  Mat18 Pn = F * P->selfadjointView<Eigen::Upper>() * F.transpose();
  // White-noise jerk over dt, per axis for (pos, vel, acc) and (rot, rate, ang acc).
  const double d2 = dt * dt, d3 = d2 * dt, d4 = d3 * dt, d5 = d4 * dt;
  const double q[3][3] = {{d5 / 20, d4 / 8, d3 / 6}, {d4 / 8, d3 / 3, d2 / 2}, {d3 / 6, d2 / 2, dt}};
  const int lin[3] = {0, 6, 12}, ang[3] = {3, 9, 15};
  const double ql = opt_.q_lin_jerk * q_scale, qa = opt_.q_ang_jerk * q_scale;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) {
        Pn(lin[i] + k, lin[j] + k) += ql * q[i][j];
        Pn(ang[i] + k, ang[j] + k) += qa * q[i][j];
      }
  *P = 0.5 * (Pn + Pn.transpose());
}

int Tracker::CollectHits(const SolveInput& in, int* invalid, std::string* why) {
  nhits_ = 0;
  *invalid = 0;
  const int need = 2 * std::max(in.num_obs, 0);
  if (static_cast<int>(hits_.size()) < need) hits_.resize(need);  // only beyond 64 receivers
  for (int i = 0; i < in.num_obs; ++i) {
    const Observation& o = in.obs[i];
    for (int m = 0; m < 2; ++m) {
      if (!std::isfinite(o.theta[m]) || o.theta[m] < 0 || o.theta[m] >= kTwoPi || !o.landmark.allFinite()) {
        if (*invalid == 0 && why) {
          char buf[160];
          std::snprintf(buf, sizeof buf, "receiver %d: hit %d (angle %g) is invalid and skipped", o.receiver_id,
                        m + 1, o.theta[m]);
          *why = buf;
        }
        ++*invalid;
        continue;
      }
      Hit& h = hits_[nhits_++];
      h.landmark = o.landmark;
      h.receiver_id = o.receiver_id;
      h.plane = m;
      h.axis = -1;
      h.tau = o.theta[m] / in.omega;
      h.theta = o.theta[m];
      h.accepted = true;
    }
  }
  nangle_ = nhits_;
  const int nr = in.rates ? std::max(in.num_rates, 0) : 0;
  if (static_cast<int>(hits_.size()) < nhits_ + 3 * nr) hits_.resize(nhits_ + 3 * nr);  // beyond the reserve only
  for (int i = 0; i < nr; ++i) {
    const RateSample& g = in.rates[i];
    if (!std::isfinite(g.t) || !g.w.allFinite() || std::fabs(g.t) > opt_.max_gap_s) {
      if (*invalid == 0 && why) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "gyro sample %d (t %g s after the strobe) is invalid and skipped", i, g.t);
        *why = buf;
      }
      ++*invalid;
      continue;
    }
    for (int k = 0; k < 3; ++k) {
      Hit& h = hits_[nhits_++];
      h.landmark.setZero();
      h.receiver_id = -1;
      h.plane = 0;
      h.axis = k;
      h.tau = g.t;
      h.theta = g.w[k];
      h.accepted = true;
    }
  }
  return nangle_;
}

void Tracker::Evaluate(const TransmitterCalibration& cal, const State& x, double q_scale) {
  const double ql = opt_.q_lin_jerk * q_scale, qa = opt_.q_ang_jerk * q_scale;
  const double s2 = cal.sigma * cal.sigma;
  for (int j = 0; j < nhits_; ++j) {
    Hit& h = hits_[j];
    const double tau = h.tau, t2 = 0.5 * tau * tau;
    const Vec3 phi = x.w * tau + x.alpha * t2;
    const Mat3 R = so3::Exp(phi);
    const Mat3 Ct = R * x.C;
    if (h.axis >= 0) {
      // Gyro row: z = (C(t)^T w(t))[axis], w(t) = w + alpha tau. With the
      // left perturbation C(t)' = Exp(e) C(t), e = R dr + J_l (tau dw +
      // tau^2/2 dalpha): dz/de = C(t)^T [w(t)]x.
      const Vec3 wt = x.w + x.alpha * tau;
      const Eigen::RowVector3d row = Ct.col(h.axis).transpose();  // e_axis^T C(t)^T
      const Eigen::RowVector3d de = row * so3::Hat(wt);
      const Mat3 Jl = so3::LeftJacobian(phi);
      h.r = h.theta - row.dot(wt);
      h.H.setZero();
      h.H.segment<3>(3) = de * R;
      h.H.segment<3>(9) = row + tau * de * Jl;
      h.H.segment<3>(15) = tau * row + t2 * de * Jl;
      // The rate wanders by q tau^3 / 3 between the strobe and the sample.
      const double at = std::fabs(tau);
      h.var = opt_.gyro_sigma * opt_.gyro_sigma + qa * at * at * at / 3.0;
      continue;
    }
    const Vec3 T = x.p + x.v * tau + x.a * t2;
    const Vec3 rr = h.landmark - T;
    const Vec3 pb = Ct.transpose() * rr;
    const Plane& pl = cal.planes[h.plane];
    double th;
    if (!PredictHit(pl, pb, &th)) {
      // Out of the fan's reach at this state: no information from this hit.
      h.r = 0;
      h.var = s2;
      h.H.setZero();
      h.accepted = false;
      continue;
    }
    h.r = WrapPi(h.theta - th);
    const Eigen::RowVector3d g = HitAngleGradient(pl, pb);
    const Vec3 hn = Ct * g.transpose();  // gradient w.r.t. the nav point, in N axes
    const Vec3 hr = hn.cross(rr);        // w.r.t. the left rotation perturbation at t_m
    const Mat3 Jl = so3::LeftJacobian(phi);
    const Eigen::RowVector3d hrJ = hr.transpose() * Jl;
    h.H.segment<3>(0) = -hn.transpose();
    h.H.segment<3>(3) = hr.transpose() * R;
    h.H.segment<3>(6) = -tau * hn.transpose();
    h.H.segment<3>(9) = tau * hrJ;
    h.H.segment<3>(12) = -t2 * hn.transpose();
    h.H.segment<3>(15) = t2 * hrJ;
    // Process noise between the strobe and the hit (not in the state): the
    // pose at t_m wanders by q tau^5 / 20 per axis.
    const double at = std::fabs(tau);  // hits of earlier revolutions (young-track batch) have tau < 0
    const double t5 = at * at * at * at * at / 20.0;
    h.var = s2 + t5 * (ql * hn.squaredNorm() + qa * hr.squaredNorm());
  }
}

Tracker::FuseStats Tracker::Fuse(const TransmitterCalibration& cal, const State& x0, const Mat18& P0,
                                 const Vec18& delta0, bool gate, int max_iterations, double q_scale, State* x,
                                 Mat18* P) {
  FuseStats st;
  // Scaled coordinates (unit prior variances) for conditioning: delta = D ds.
  Vec18 D = P0.diagonal().cwiseMax(1e-300).cwiseSqrt();
  const Vec18 Dinv = D.cwiseInverse();
  Mat18 Corr = Dinv.asDiagonal() * P0 * Dinv.asDiagonal();
  Eigen::LLT<Mat18> llt(Corr);
  if (llt.info() != Eigen::Success) return st;
  const Mat18 Cinv = llt.solve(Mat18::Identity());
  Vec18 ds = Dinv.cwiseProduct(delta0);
  State xi = BoxPlus(x0, delta0);
  Mat18 A;
  bool converged = false;
  for (int it = 0;; ++it) {
    Evaluate(cal, xi, q_scale);
    if (it == 0) {
      for (int j = 0; j < nhits_; ++j) {
        Hit& h = hits_[j];
        if (!h.accepted) continue;
        if (gate) {
          const double S = h.H * P0.selfadjointView<Eigen::Upper>() * h.H.transpose() + h.var;
          h.accepted = h.r * h.r <= gate_chi2_ * S;
        }
      }
    }
    A = Cinv;
    Vec18 b = Vec18::Zero();
    double cost = ds.dot(Cinv * ds), ss = 0, row_cost = 0;
    int acc = 0, rows = 0;
    for (int j = 0; j < nhits_; ++j) {
      const Hit& h = hits_[j];
      if (!h.accepted) continue;
      const Row18 Hs = h.H.cwiseProduct(D.transpose());
      const double wgt = 1.0 / h.var;
      A.selfadjointView<Eigen::Upper>().rankUpdate(Hs.transpose(), wgt);
      b.noalias() += (wgt * (h.r + Hs.dot(ds))) * Hs.transpose();
      cost += h.r * h.r * wgt;
      if (h.axis >= 0) {
        ++rows;
        row_cost += h.r * h.r * wgt;
        continue;
      }
      ss += h.r * h.r;
      ++acc;
    }
    st.accepted = acc;
    st.rate_rows = rows;
    st.nis_hits = cost - row_cost;
    st.nis = cost;
    st.ss = ss;
    if (it >= max_iterations || converged) break;
    Eigen::LLT<Mat18, Eigen::Upper> la(A);
    if (la.info() != Eigen::Success) return st;
    const Vec18 dn = la.solve(b);
    const double step = (dn - ds).cwiseAbs().maxCoeff();
    ds = dn;
    xi = BoxPlus(x0, D.cwiseProduct(ds));
    ++st.iterations;
    converged = step < 1e-6;
  }
  Eigen::LLT<Mat18, Eigen::Upper> la(A);
  if (la.info() != Eigen::Success) return st;
  const Mat18 Ainv = la.solve(Mat18::Identity());
  // -2 log of the revolution's marginal likelihood (Laplace approximation at
  // the optimum, constants dropped): the cost, plus log det(P0 A) =
  // log det(Corr) + log det(A) in scaled coordinates, plus the hits' log
  // variances; a gated hit counts as if it had been at the gate.
  double logdet = 0;
  for (int i = 0; i < kDim; ++i)
    logdet += 2.0 * (std::log(llt.matrixL()(i, i)) + std::log(la.matrixU()(i, i)));
  for (int j = 0; j < nhits_; ++j) {
    const Hit& h = hits_[j];
    logdet += std::log(h.var);
    if (!h.accepted) logdet += gate_chi2_;
  }
  st.nll = st.nis + logdet;
  Mat18 Pn = D.asDiagonal() * Ainv * D.asDiagonal();
  *P = 0.5 * (Pn + Pn.transpose());
  *x = xi;
  CountHits(nhits_, &st.rejected, &st.receivers);
  st.ok = true;
  return st;
}

void Tracker::CountHits(int n, int* rejected, int* receivers) const {
  *rejected = 0;
  *receivers = 0;
  for (int j = 0; j < n; ++j) {
    const Hit& h = hits_[j];
    if (h.axis >= 0) continue;  // gyro rows: neither hits nor receivers
    if (!h.accepted) {
      ++*rejected;
      continue;
    }
    // A receiver counts once however many of its hits were accepted.
    bool seen = false;
    for (int k = j - 1; k >= 0 && k >= j - 3; --k)
      if (hits_[k].accepted && hits_[k].receiver_id == h.receiver_id) seen = true;
    *receivers += !seen;
  }
}

Tracker::Outcome Tracker::Lose(const char* why, int hits_rejected, SolveResult* out) {
  out->Fail(SolveStatus::HIGH_RESIDUAL, why);
  out->hits_rejected = hits_rejected;
  initialized_ = false;
  return Outcome::kLost;
}

void Tracker::Report(const FuseStats& s, int invalid, const std::string& why, SolveResult* out) const {
  out->pose.C = x_.C;
  out->pose.T = x_.p;
  out->covariance = P_.topLeftCorner<6, 6>();
  out->has_covariance = true;
  out->has_twist = true;
  out->twist.v = x_.v;
  out->twist.w = x_.w;
  out->twist_covariance = P_.block<6, 6>(6, 6);  // (v, w): state order p, r, v, w, a, alpha
  out->rms_residual_rad = s.accepted ? std::sqrt(s.ss / s.accepted) : 0.0;
  out->receivers_used = s.receivers;
  out->iterations = s.iterations;
  out->hits_rejected = s.rejected + invalid;
  out->nis = s.nis;
  out->nis_dof = s.accepted + s.rate_rows;
  out->candidates = 0;
  const double sp = std::sqrt(P_.diagonal().segment<3>(0).maxCoeff());
  const double sr = std::sqrt(P_.diagonal().segment<3>(3).maxCoeff());
  char buf[200];
  if (s.accepted < opt_.min_ok_hits) {
    std::snprintf(buf, sizeof buf, "tracker: %d hits accepted (%d rejected), OK needs %d", s.accepted,
                  out->hits_rejected, opt_.min_ok_hits);
    out->Fail(SolveStatus::INSUFFICIENT_RECEIVERS, buf);
  } else if (track_revolutions_ < opt_.min_track_revolutions) {
    std::snprintf(buf, sizeof buf, "tracker: converging, revolution %d of a new track (OK from %d)",
                  track_revolutions_, opt_.min_track_revolutions);
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
  } else if (sp > opt_.max_position_sigma_m || sr > opt_.max_rotation_sigma_rad) {
    std::snprintf(buf, sizeof buf, "tracker: converging, sigma %.3g m / %.3g rad above %.3g m / %.3g rad", sp, sr,
                  opt_.max_position_sigma_m, opt_.max_rotation_sigma_rad);
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
  } else {
    out->status = SolveStatus::OK;
    out->message.clear();
    if (invalid) out->message = why;  // an OK pose can still say what was skipped
  }
}

bool Tracker::Implausible(const FuseStats& f) const {
  const int dof = f.accepted + f.rate_rows;
  if (dof <= 0) return false;
  const double thr = dof < static_cast<int>(nis_threshold_.size()) ? nis_threshold_[dof]
                                                                    : ChiSquareQuantile(dof, opt_.nis_probability);
  return f.nis > thr;
}

bool Tracker::DropWorst(const Mat18& P) {
  int worst = -1;
  double wq = gate_chi2_;
  for (int j = 0; j < nhits_; ++j) {
    const Hit& h = hits_[j];
    if (!h.accepted) continue;
    // Residual variance after the fit: var - H P H^T (the hit's share removed).
    const double v = std::max(h.var - h.H * P.selfadjointView<Eigen::Upper>() * h.H.transpose(), 1e-3 * h.var);
    const double q = h.r * h.r / v;
    if (q > wq) {
      wq = q;
      worst = j;
    }
  }
  if (worst < 0) return false;
  hits_[worst].accepted = false;
  return true;
}

Tracker::Outcome Tracker::Update(const SolveInput& in, double t, SolveResult* out) {
  if (!in.calib || (in.num_obs > 0 && !in.obs) || !(in.omega > 0) || NeedsSeed(t)) {
    out->Fail(SolveStatus::INVALID_INPUT, "tracker: no track to continue, or input without calibration");
    initialized_ = false;
    return Outcome::kLost;
  }
  const TransmitterCalibration& cal = *in.calib;
  const double dt = t - t_;
  int invalid = 0;
  CollectHits(in, &invalid, &why_);
  if (track_revolutions_ < std::min(opt_.min_track_revolutions, kYoungRevolutions) && nyoung_ > 0)
    return UpdateYoung(cal, t, invalid, out);
  const Vec18 zero = Vec18::Zero();
  State xp = x_, xn;
  Mat18 Pp = P_, Pn;
  auto lost = [&](const FuseStats& f) {
    return !f.ok || (nangle_ >= opt_.lost_min_hits && f.rejected > opt_.lost_fraction * nangle_);
  };
  // Many hits gated at once is a manoeuvre more likely than outliers (the
  // gate would otherwise hide it from the NIS).
  auto suspicious = [&](const FuseStats& f) {
    return f.rejected >= std::max(opt_.manoeuvre_min_gated, static_cast<int>(0.25 * nangle_ + 0.5));
  };
  // One attempt with the process noise scaled by qs: gate against the
  // prediction, fuse, and while the revolution's NIS is implausible drop the
  // hit that is itself the most implausible after the fit (an outlier the
  // gate let through while the prediction was loose), at most max_drops.
  auto attempt = [&](double qs, bool step) {
    for (int j = 0; j < nhits_; ++j) hits_[j].accepted = true;
    xp = x_;
    Pp = P_;
    Predict(dt, qs, &xp, &Pp);
    if (step) {
      // An acceleration step at the strobe (a motor command): the linear and
      // angular accelerations jump by N(0, step_sigma^2) per axis.
      const double sl = opt_.accel_step_sigma, sa = opt_.ang_accel_step_sigma;
      for (int k = 0; k < 3; ++k) {
        Pp(12 + k, 12 + k) += sl * sl;
        Pp(15 + k, 15 + k) += sa * sa;
      }
    }
    FuseStats f = Fuse(cal, xp, Pp, zero, true, opt_.iterations, qs, &xn, &Pn);
    for (int k = 0; k < 3 && f.ok && Implausible(f) && DropWorst(Pn); ++k)
      f = Fuse(cal, xp, Pp, zero, false, opt_.iterations, qs, &xn, &Pn);
    return f;
  };
  auto implausible = [&](const FuseStats& f) { return lost(f) || Implausible(f); };
  FuseStats s = attempt(1.0, false);
  bool manoeuvre = false;
  const bool bad = implausible(s) || suspicious(s);
  // Unlikely overall, or without its gyro rows (many good gyro rows would
  // otherwise dilute the evidence of a step in the hits).
  auto unlikely = [&](double nis, int dof) {
    return dof > 0 && dof < static_cast<int>(soft_threshold_.size()) && nis > soft_threshold_[dof];
  };
  const bool soft = unlikely(s.nis, s.accepted + s.rate_rows) || (s.rate_rows > 0 && unlikely(s.nis_hits, s.accepted));
  if (bad || soft) {
    // Maybe a manoeuvre. The candidates are the nominal attempt, an
    // acceleration step at the strobe, and (when neither explains the
    // revolution, or many hits were gated) the process noise inflated over
    // the whole state. A plausible candidate (NIS below the nis_probability
    // quantile, not lost) replaces the current best when its marginal
    // likelihood of the revolution, penalised by the prior odds of a
    // manoeuvre, is higher, or when the best is implausible: a
    // likelihood-ratio test in which each model's extra freedom costs its
    // log-determinant and each gated hit costs the gate (each candidate
    // gates against its own prediction).
    bool best_ok = !implausible(s);
    double best_score = s.nll;
    State xb = xn;
    Mat18 Pb = Pn;
    FuseStats sb = s;
    auto consider = [&](const FuseStats& f) {
      if (implausible(f) || (best_ok && !(f.nll + manoeuvre_penalty_ < best_score))) return;
      best_ok = true;
      best_score = f.nll + manoeuvre_penalty_;
      xb = xn;
      Pb = Pn;
      sb = f;
      manoeuvre = true;
    };
    consider(attempt(1.0, true));
    if (!best_ok || (!manoeuvre && suspicious(sb))) consider(attempt(opt_.manoeuvre_inflation, false));
    if (!best_ok) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "tracker: track lost (%d of %d hits rejected, NIS %.3g over %d hits even with the process "
                    "noise x%g)",
                    s.rejected, nangle_, s.nis, s.accepted, opt_.manoeuvre_inflation);
      return Lose(buf, s.rejected + invalid, out);
    }
    s = sb;
    xn = xb;
    Pn = Pb;
  }
  // Many hits gated even by the best model: the revolution is not explained
  // (flagged below); several such revolutions in a row is a track that
  // follows a wrong pose with a subset of the hits (a bad seed): lost.
  const bool unexplained = suspicious(s);
  suspicious_run_ = unexplained ? suspicious_run_ + 1 : 0;
  if (suspicious_run_ >= opt_.lost_unexplained_revolutions) {
    char buf[200];
    std::snprintf(buf, sizeof buf, "tracker: track lost (%d revolutions in a row with %d or more of their hits gated)",
                  suspicious_run_, std::max(opt_.manoeuvre_min_gated, 1));
    return Lose(buf, s.rejected + invalid, out);
  }
  x_ = xn;
  P_ = Pn;
  t_ = t;
  ++track_revolutions_;
  Report(s, invalid, why_, out);
  if (unexplained && out->status == SolveStatus::OK) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "tracker: %d of %d hits gated, the revolution is not explained by the track",
                  s.rejected, nangle_);
    out->status = SolveStatus::HIGH_RESIDUAL;
    out->message = buf;
  }
  out->manoeuvre = manoeuvre;
  return Outcome::kTracked;
}

void Tracker::KeepYoung(int n, double t) {
  for (int j = 0; j < n; ++j) {
    if (!hits_[j].accepted) continue;
    if (nyoung_ >= static_cast<int>(young_.size())) young_.resize(young_.size() + 128);  // beyond 64 receivers only
    young_[nyoung_] = hits_[j];
    young_[nyoung_].tau += t;  // kept with its absolute time
    ++nyoung_;
  }
}

Tracker::Outcome Tracker::UpdateYoung(const TransmitterCalibration& cal, double t, int invalid, SolveResult* out) {
  // The first revolutions of a track are fitted again together, from the
  // new track's prior, rather than filtered: one revolution (2 hits per
  // receiver) does not determine the 18 states, so the first update's
  // linearisation point can be far off in its poorly observed directions
  // (the motion), and a filter would carry that point's Jacobians on as a
  // confident, biased prior. Their process noise (white jerk over a few
  // revolutions) is left in the hit variances (|tau|^5 term).
  const int ncur = nhits_;
  if (static_cast<int>(hits_.size()) < ncur + nyoung_) hits_.resize(ncur + nyoung_);  // beyond 64 receivers only
  for (int k = 0; k < nyoung_; ++k) {
    hits_[ncur + k] = young_[k];
    hits_[ncur + k].tau = young_[k].tau - t;
  }
  nhits_ = ncur + nyoung_;
  State xp = x_, xn;
  Mat18 Pp = P_, Pn;
  Predict(t - t_, 1.0, &xp, &Pp);
  Mat18 P0 = InitCovariance();
  // The prior is centred at the prediction (the previous batch's estimate):
  // its sigmas are orders of magnitude looser than the data.
  const Vec18 zero = Vec18::Zero();
  for (int j = 0; j < nhits_; ++j) hits_[j].accepted = true;
  FuseStats s = Fuse(cal, xp, P0, zero, false, opt_.init_iterations, 1.0, &xn, &Pn);
  for (int k = 0; k < 3 && s.ok && Implausible(s) && DropWorst(Pn); ++k)
    s = Fuse(cal, xp, P0, zero, false, opt_.init_iterations, 1.0, &xn, &Pn);
  // This revolution's share of the statistics.
  int rejected = 0, receivers = 0;
  CountHits(ncur, &rejected, &receivers);
  if (!s.ok || Implausible(s) || (nangle_ >= opt_.lost_min_hits && rejected > opt_.lost_fraction * nangle_)) {
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "tracker: track lost while young (%d of %d hits of the revolution rejected, NIS %.3g over %d hits "
                  "of %d revolutions)",
                  rejected, nangle_, s.nis, s.accepted, track_revolutions_ + 1);
    return Lose(buf, rejected + invalid, out);
  }
  KeepYoung(ncur, t);
  x_ = xn;
  P_ = Pn;
  t_ = t;
  ++track_revolutions_;
  s.rejected = rejected;
  s.receivers = receivers;
  suspicious_run_ = 0;
  Report(s, invalid, why_, out);
  out->manoeuvre = false;
  return Outcome::kTracked;
}

Tracker::Mat18 Tracker::InitCovariance() const {
  Vec18 sd;
  sd << Vec3::Constant(opt_.init_position_sigma_m), Vec3::Constant(opt_.init_rotation_sigma_rad),
      Vec3::Constant(opt_.init_velocity_sigma), Vec3::Constant(opt_.init_rate_sigma),
      Vec3::Constant(opt_.init_accel_sigma), Vec3::Constant(opt_.init_ang_accel_sigma);
  return sd.cwiseProduct(sd).asDiagonal();
}

void Tracker::Initialize(const SolveInput& in, double t, const Pose& seed, const Twist* seed_twist,
                         SolveResult* out) {
  initialized_ = false;
  if (!in.calib || (in.num_obs > 0 && !in.obs) || !(in.omega > 0)) {
    out->Fail(SolveStatus::INVALID_INPUT, "tracker: input without calibration or observations");
    return;
  }
  State x0;
  x0.p = seed.T;
  x0.C = seed.C;
  const Mat18 P0 = InitCovariance();
  Vec18 d0 = Vec18::Zero();
  if (seed_twist) {
    d0.segment<3>(6) = seed_twist->v;
    d0.segment<3>(9) = seed_twist->w;
  }
  int invalid = 0;
  CollectHits(in, &invalid, &why_);
  State xn;
  Mat18 Pn;
  for (int j = 0; j < nhits_; ++j) hits_[j].accepted = true;
  FuseStats s = Fuse(*in.calib, x0, P0, d0, false, opt_.init_iterations, 1.0, &xn, &Pn);
  for (int k = 0; k < 3 && s.ok && Implausible(s) && DropWorst(Pn); ++k)
    s = Fuse(*in.calib, x0, P0, d0, false, opt_.init_iterations, 1.0, &xn, &Pn);
  if (!s.ok) {
    out->Fail(SolveStatus::NOT_CONVERGED, "tracker: initialisation failed (information matrix not positive definite)");
    return;
  }
  if (Implausible(s)) {
    // The seed does not explain its own revolution (an outlier in the
    // single-revolution solve): no track; the next revolution seeds again.
    char buf[160];
    std::snprintf(buf, sizeof buf, "tracker: the seed does not explain the revolution (NIS %.3g over %d hits), no track",
                  s.nis, s.accepted);
    out->Fail(SolveStatus::HIGH_RESIDUAL, buf);
    out->hits_rejected = s.rejected + invalid;
    return;
  }
  x_ = xn;
  P_ = Pn;
  t_ = t;
  initialized_ = true;
  nyoung_ = 0;
  KeepYoung(nhits_, t);
  track_revolutions_ = 1;
  suspicious_run_ = 0;
  Report(s, invalid, why_, out);
  out->manoeuvre = false;
}

}  // namespace lps
