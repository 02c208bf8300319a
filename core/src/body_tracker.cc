#include <lps/body_tracker.h>
#include <lps/fixed_model.h>
#include <lps/lighthouse.h>
#include <lps/so3.h>
#include <lps/tracker.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace lps {

namespace {
constexpr double kGravity = 9.80665;  // m/s^2, along -z of N
}  // namespace

double Lh2HitTime(const FixedTransmitter& tx, double t_log, double latency, int sweep, double angle) {
  const double phase = WrapTwoPi(tx.sweep_phase[sweep] + angle);
  return t_log - latency - tx.period_s + phase / tx.Omega();
}

bool BodyTracker::PredictAngle(const FixedTransmitter& tx, const Vec3& sensor_nav, int sweep, double* angle) {
  const Vec3 q = tx.pose.C.transpose() * (sensor_nav - tx.pose.T);
  return FixedInReach(tx, q, sweep) && FixedAngle(tx, q, sweep, angle);
}

BodyTracker::BodyTracker(const SiteConfig& site, const Body& body) : site_(&site), body_(body), o_(site.tracker) {
  window_.reserve(16);
  accepted_.reserve(64);
}

void BodyTracker::Reset() {
  tracking_ = false;
  window_.clear();
  bad_in_row_ = 0;
  still_count_ = 0;
  still_ = false;
}

BodyTracker::State BodyTracker::Plus(const State& x, const VecN& d) {
  State y = x;
  y.p += d.segment<3>(0);
  y.v += d.segment<3>(3);
  y.C = so3::Exp(d.segment<3>(6)) * x.C;
  y.w += d.segment<3>(9);
  y.ba += d.segment<3>(12);
  return y;
}

void BodyTracker::Predict(double t) {
  const double dt = t - t_;
  if (!(dt > 0)) return;
  MatN F = MatN::Identity();
  F.block<3, 3>(0, 3) = dt * Mat3::Identity();
  double q_lin = o_.q_accel;
  if (UseAcc()) {
    // a = C (R f - b) + g, held over the step.
    const Vec3 f = x_.C * (body_.imu.R_body_imu * (acc_ - x_.ba));
    const Vec3 a = f + Vec3(0, 0, -kGravity);
    x_.p += x_.v * dt + 0.5 * dt * dt * a;
    x_.v += a * dt;
    const Mat3 Hf = so3::Hat(f);
    const Mat3 CR = x_.C * body_.imu.R_body_imu;
    F.block<3, 3>(0, 6) = -0.5 * dt * dt * Hf;
    F.block<3, 3>(3, 6) = -dt * Hf;
    F.block<3, 3>(0, 12) = -0.5 * dt * dt * CR;
    F.block<3, 3>(3, 12) = -dt * CR;
    q_lin = still_ ? std::min(body_.imu.acc_q, o_.still_acc_q) : body_.imu.acc_q;
  } else {
    x_.p += x_.v * dt;
  }
  F.block<3, 3>(6, 9) = dt * so3::LeftJacobian(x_.w * dt);
  x_.C = so3::Exp(x_.w * dt) * x_.C;
  MatN Q = MatN::Zero();
  const double a = dt * dt * dt / 3, b = dt * dt / 2;
  for (int k = 0; k < 3; ++k) {
    Q(k, k) = a * q_lin;
    Q(k, 3 + k) = Q(3 + k, k) = b * q_lin;
    Q(3 + k, 3 + k) = dt * q_lin;
    Q(12 + k, 12 + k) = dt * body_.imu.acc_bias_walk;
    Q(6 + k, 6 + k) = a * o_.q_ang_accel;
    Q(6 + k, 9 + k) = Q(9 + k, 6 + k) = b * o_.q_ang_accel;
    Q(9 + k, 9 + k) = dt * o_.q_ang_accel;
  }
  P_ = F * P_ * F.transpose() + Q;
  t_ = t;
}

bool BodyTracker::HitRow(const State& x, const FixedTransmitter& tx, const AngleHit& h, double* r,
                         Eigen::Matrix<double, 1, kN>* H, double* dtheta_dt) const {
  const double dt = h.t - t_;
  const Mat3 Rdt = so3::Exp(x.w * dt);
  const Vec3 cs = x.C * body_.sensors[h.sensor];
  const Vec3 y = Rdt * cs;
  Vec3 P = y + x.p + x.v * dt;
  Vec3 dP_dt = x.v + x.w.cross(y);  // the sensor's velocity at the hit
  if (UseAcc()) {
    const Vec3 a = x.C * (body_.imu.R_body_imu * (acc_ - x.ba)) + Vec3(0, 0, -kGravity);
    P += 0.5 * dt * dt * a;
    dP_dt += dt * a;
  }
  const Vec3 q = tx.pose.C.transpose() * (P - tx.pose.T);
  Eigen::RowVector3d gq;
  double pred;
  if (!FixedAngle(tx, q, h.sweep, &pred, &gq)) return false;
  const Eigen::RowVector3d g = gq * tx.pose.C.transpose();
  *r = WrapPi(h.angle - pred);
  if (dtheta_dt) *dtheta_dt = g.dot(dP_dt);
  H->segment<3>(0) = g;
  H->segment<3>(3) = g * dt;
  H->segment<3>(6) = -g * Rdt * so3::Hat(cs);
  H->segment<3>(9) = -g * so3::Hat(y) * dt;
  H->segment<3>(12).setZero();
  return std::isfinite(*r) && H->allFinite();
}

double BodyTracker::HitVariance(const FixedTransmitter& tx, double rate) const {
  // One hit's own variance (for its gate): the angle's noise and what an
  // error of the revolution's instant makes of it, the angle moving at
  // `rate` = d theta / dt.
  return OwnVariance(tx, rate) + rate * rate * o_.hit_time_sigma_s * o_.hit_time_sigma_s;
}

double BodyTracker::OwnVariance(const FixedTransmitter& tx, double rate) const {
  return tx.sigma_rad * tx.sigma_rad + rate * rate * o_.hit_time_jitter_s * o_.hit_time_jitter_s;
}

void BodyTracker::Fill(const AngleRevolution& rev, BodyEstimate* out) const {
  out->t = rev.t;
  out->transmitter = rev.transmitter;
  out->has_pose = true;
  out->pose.C = x_.C;
  out->pose.T = x_.p;
  out->v = x_.v;
  out->w = x_.w;
  out->cov.block<3, 3>(0, 0) = P_.block<3, 3>(0, 0);
  out->cov.block<3, 3>(0, 3) = P_.block<3, 3>(0, 6);
  out->cov.block<3, 3>(3, 0) = P_.block<3, 3>(6, 0);
  out->cov.block<3, 3>(3, 3) = P_.block<3, 3>(6, 6);
  out->cov.block<3, 3>(0, 0).diagonal().array() += o_.position_floor_m * o_.position_floor_m;
  const Eigen::SelfAdjointEigenSolver<Mat3> es(out->cov.block<3, 3>(0, 0), Eigen::EigenvaluesOnly);
  out->position_sigma_m = std::sqrt(std::max(0.0, es.eigenvalues().maxCoeff()));
}

bool BodyTracker::Update(const AngleRevolution& rev, BodyEstimate* out) {
  const FixedTransmitter* tx = site_->FindTransmitter(rev.transmitter);
  Predict(rev.t);
  const double gate = Tracker::ChiSquareQuantile(1, o_.gate_probability);
  const int n = static_cast<int>(rev.hits.size());
  Eigen::Matrix<double, 1, kN> H;
  double nis = 0;
  auto gate_hits = [&](const MatN& P) {
    accepted_.clear();
    nis = 0;
    for (int i = 0; i < n; ++i) {
      double r, rate;
      if (!HitRow(x_, *tx, rev.hits[i], &r, &H, &rate)) continue;
      const double S = (H * P * H.transpose())(0, 0) + HitVariance(*tx, rate);
      if (r * r / S > gate) continue;
      nis += r * r / S;
      accepted_.push_back(i);
    }
    return static_cast<int>(accepted_.size());
  };
  int used = gate_hits(P_);
  // Many hits off together (a whole sweep, say) is the motion the model did
  // not expect rather than outliers: retry with the manoeuvre's extra
  // uncertainty of position and velocity, and keep it if it explains more.
  if (n - used >= std::max(2, n / 4)) {
    MatN Pm = P_;
    for (int k = 0; k < 3; ++k) {
      Pm(k, k) += o_.manoeuvre_position_sigma * o_.manoeuvre_position_sigma;
      Pm(3 + k, 3 + k) += o_.manoeuvre_velocity_sigma * o_.manoeuvre_velocity_sigma;
    }
    const int used_nominal = used;
    used = gate_hits(Pm);
    if (used > used_nominal) {
      P_ = Pm;
      ++stats_.manoeuvres;
    } else {
      used = gate_hits(P_);
    }
  }
  out->hits_used = used;
  out->hits_rejected = n - used;
  out->nis = nis;
  stats_.hits_rejected += n - used;
  if (used < o_.min_hits) {
    // Too little agrees with the track: no update, the covariance grows.
    if (n >= o_.min_hits && used * 2 < n) ++bad_in_row_;
    Fill(rev, out);
    out->status = SolveStatus::NOT_CONVERGED;
    out->message = "revolution not used: " + std::to_string(used) + " of " + std::to_string(n) + " hits agree with the track";
    if (bad_in_row_ >= o_.lost_revolutions) {
      ++stats_.lost;
      tracking_ = false;
      window_.clear();
      out->message += "; track lost";
    }
    return false;
  }
  bad_in_row_ = 0;
  stats_.hits_used += used;
  // Iterated EKF over the state and the revolution's common time error tau
  // (prior N(0, hit_time_sigma_s^2)): minimise |d|^2_{P^-1} + tau^2 /
  // sigma_t^2 + sum (r_i(x_pred + d) - (d theta_i / dt) tau)^2 / sigma^2.
  // tau is then marginalised: the track's covariance is the state block of
  // the joint inverse, so the hits' shared timing error counts once.
  using VecA = Eigen::Matrix<double, kN + 1, 1>;
  using MatA = Eigen::Matrix<double, kN + 1, kN + 1>;
  const State x0 = x_;
  const MatN Pinv = P_.inverse();
  const double st = o_.hit_time_sigma_s;
  VecA d = VecA::Zero();
  MatA A;
  Eigen::Matrix<double, 1, kN + 1> Ha;
  for (int it = 0; it < o_.iterations; ++it) {
    const State xi = Plus(x0, d.head<kN>());
    A.setZero();
    A.topLeftCorner<kN, kN>() = Pinv;
    VecA b = VecA::Zero();
    b.head<kN>() = -Pinv * d.head<kN>();
    if (st > 0) {
      A(kN, kN) = 1.0 / (st * st);
      b(kN) = -d(kN) / (st * st);
    } else {
      A(kN, kN) = 1.0;  // tau held at 0
    }
    for (int i : accepted_) {
      double r;
      double rate;  // d theta / dt at the hit
      if (!HitRow(xi, *tx, rev.hits[i], &r, &H, &rate)) continue;
      Ha.head<kN>() = H;
      Ha(kN) = st > 0 ? rate : 0.0;
      const double isig2 = 1.0 / OwnVariance(*tx, rate);
      A.noalias() += isig2 * Ha.transpose() * Ha;
      b.noalias() += isig2 * Ha.transpose() * (r - Ha(kN) * d(kN));
    }
    const VecA step = A.ldlt().solve(b);
    if (!step.allFinite()) break;
    d += step;
    if (step.norm() < 1e-10) break;
  }
  x_ = Plus(x0, d.head<kN>());
  const MatA Ainv = A.inverse();
  P_ = Ainv.topLeftCorner<kN, kN>();
  P_ = 0.5 * (P_ + P_.transpose());
  ++stats_.updates;
  Fill(rev, out);
  if (2 * used <= n) {
    // Half the revolution or more disagreed with the track: updated, but
    // not vouched for.
    out->status = SolveStatus::NOT_CONVERGED;
    out->message = "only " + std::to_string(used) + " of " + std::to_string(n) + " hits agree with the track";
  } else if (out->position_sigma_m <= o_.max_position_sigma_m) {
    out->status = SolveStatus::OK;
  } else {
    out->status = SolveStatus::DEGENERATE_GEOMETRY;
    char buf[96];
    std::snprintf(buf, sizeof buf, "weak geometry: position sigma %.1f mm > %.1f mm", 1e3 * out->position_sigma_m,
                  1e3 * o_.max_position_sigma_m);
    out->message = buf;
  }
  return true;
}

bool BodyTracker::TryStart(const AngleRevolution& rev, BodyEstimate* out) {
  // Keep the revolutions of the last init_window_s.
  window_.erase(std::remove_if(window_.begin(), window_.end(),
                               [&](const AngleRevolution& w) { return rev.t - w.t > o_.init_window_s; }),
                window_.end());
  window_.push_back(rev);
  // The latest revolution of each transmitter.
  std::vector<const AngleRevolution*> latest;
  for (auto it = window_.rbegin(); it != window_.rend(); ++it) {
    bool have = false;
    for (const auto* l : latest) have |= l->transmitter == it->transmitter;
    if (!have) latest.push_back(&*it);
  }
  if (latest.size() < 2) return false;
  // Rays of each sensor from each transmitter that saw both sweeps.
  const int ns = static_cast<int>(body_.sensors.size());
  std::vector<Vec3> sum(ns, Vec3::Zero());
  std::vector<int> rays(ns, 0);
  std::vector<Vec3> origin, dir;
  std::vector<int> sensor_of;
  for (const auto* r : latest) {
    const FixedTransmitter* tx = site_->FindTransmitter(r->transmitter);
    for (int s = 0; s < ns; ++s) {
      double raw[2];
      int have = 0;
      for (const auto& h : r->hits)
        if (h.sensor == s) {
          raw[h.sweep] = h.angle;
          have |= 1 << h.sweep;
        }
      if (have != 3) continue;
      Vec3 o, u;
      if (!FixedLine(*tx, raw, &o, &u)) continue;
      origin.push_back(tx->pose.ToNav(o));
      dir.push_back(tx->pose.C * u);
      sensor_of.push_back(s);
    }
  }
  // Triangulate each sensor (least squares over its rays).
  std::vector<Vec3> body_pts, nav_pts;
  for (int s = 0; s < ns; ++s) {
    Mat3 M = Mat3::Zero();
    Vec3 b = Vec3::Zero();
    int k = 0;
    for (size_t i = 0; i < sensor_of.size(); ++i) {
      if (sensor_of[i] != s) continue;
      const Mat3 Pp = Mat3::Identity() - dir[i] * dir[i].transpose();
      M += Pp;
      b += Pp * origin[i];
      ++k;
    }
    if (k < 2) continue;
    const Eigen::JacobiSVD<Mat3> svd(M);
    if (svd.singularValues()(2) < 1e-6 * svd.singularValues()(0)) continue;
    body_pts.push_back(body_.sensors[s]);
    nav_pts.push_back(M.ldlt().solve(b));
  }
  if (body_pts.size() < 3) return false;
  // Kabsch: nav = C body + p.
  Vec3 cb = Vec3::Zero(), cn = Vec3::Zero();
  for (size_t i = 0; i < body_pts.size(); ++i) {
    cb += body_pts[i];
    cn += nav_pts[i];
  }
  cb /= body_pts.size();
  cn /= nav_pts.size();
  Mat3 Hm = Mat3::Zero();
  for (size_t i = 0; i < body_pts.size(); ++i) Hm += (nav_pts[i] - cn) * (body_pts[i] - cb).transpose();
  Eigen::JacobiSVD<Mat3> svd(Hm, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 D = Mat3::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() > 0 ? 1 : -1;
  State x;
  x.C = svd.matrixU() * D * svd.matrixV().transpose();
  x.p = cn - x.C * cb;
  // Refine the static pose on every hit of the latest revolutions
  // (Gauss-Newton, velocity and rate held at zero).
  t_ = rev.t;
  double tmin = rev.t;
  Eigen::Matrix<double, 6, 6> A;
  Eigen::Matrix<double, 1, kN> H;
  int used = 0;
  for (int it = 0; it < 10; ++it) {
    A.setZero();
    Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
    used = 0;
    for (const auto* r : latest) {
      const FixedTransmitter* tx = site_->FindTransmitter(r->transmitter);
      tmin = std::min(tmin, r->t);
      for (const auto& h0 : r->hits) {
        AngleHit h = h0;
        h.t = t_;  // static
        double res;
        if (!HitRow(x, *tx, h, &res, &H)) continue;
        Eigen::Matrix<double, 1, 6> J;
        J << H.segment<3>(0), H.segment<3>(6);
        const double w = 1.0 / (tx->sigma_rad * tx->sigma_rad);
        A.noalias() += w * J.transpose() * J;
        b.noalias() += w * J.transpose() * res;
        ++used;
      }
    }
    const Eigen::Matrix<double, 6, 1> step = A.ldlt().solve(b);
    if (!step.allFinite()) return false;
    VecN d = VecN::Zero();
    d.segment<3>(0) = step.segment<3>(0);
    d.segment<3>(6) = step.segment<3>(3);
    x = Plus(x, d);
    if (step.norm() < 1e-10) break;
  }
  const Eigen::Matrix<double, 6, 6> cov = A.inverse();
  if (!cov.allFinite()) return false;
  // The prior: the static fit's covariance, widened by what an unknown
  // velocity moves the body over the window.
  const double spread = rev.t - tmin;
  const double motion = o_.init_velocity_sigma * spread;
  P_.setZero();
  P_.block<3, 3>(0, 0) = cov.block<3, 3>(0, 0) + motion * motion * Mat3::Identity();
  P_.block<3, 3>(6, 6) = cov.block<3, 3>(3, 3) + std::pow(o_.init_rate_sigma * spread, 2) * Mat3::Identity();
  P_.block<3, 3>(3, 3) = o_.init_velocity_sigma * o_.init_velocity_sigma * Mat3::Identity();
  P_.block<3, 3>(9, 9) = o_.init_rate_sigma * o_.init_rate_sigma * Mat3::Identity();
  P_.block<3, 3>(12, 12) = body_.imu.acc_bias_sigma * body_.imu.acc_bias_sigma * Mat3::Identity();
  x_ = x;
  tracking_ = true;
  bad_in_row_ = 0;
  window_.clear();
  ++stats_.starts;
  Fill(rev, out);
  out->hits_used = used;
  out->status = SolveStatus::NOT_CONVERGED;
  out->message = "track started";
  return true;
}

BodyEstimate BodyTracker::AddRevolution(const AngleRevolution& rev) {
  BodyEstimate out;
  out.t = rev.t;
  out.transmitter = rev.transmitter;
  ++stats_.revolutions;
  const FixedTransmitter* tx = site_->FindTransmitter(rev.transmitter);
  if (!tx) {
    out.status = SolveStatus::INVALID_INPUT;
    out.message = "unknown transmitter " + std::to_string(rev.transmitter);
    stats_.hits_invalid += static_cast<int64_t>(rev.hits.size());
    return out;
  }
  for (const auto& h : rev.hits) {
    if (h.sensor < 0 || h.sensor >= static_cast<int>(body_.sensors.size()) || h.sweep < 0 || h.sweep > 1 ||
        !std::isfinite(h.angle) || !std::isfinite(h.t)) {
      out.status = SolveStatus::INVALID_INPUT;
      out.message = "hit of sensor " + std::to_string(h.sensor) + " sweep " + std::to_string(h.sweep) +
                    ": no such sensor or sweep on body " + std::to_string(body_.id) + ", or not finite";
      stats_.hits_invalid += static_cast<int64_t>(rev.hits.size());
      return out;
    }
  }
  if (tracking_ && (rev.t < t_ - 1e-3 || rev.t - t_ > o_.max_gap_s)) {
    tracking_ = false;
    window_.clear();
  }
  if (!tracking_) {
    if (!TryStart(rev, &out)) {
      out.status = SolveStatus::INSUFFICIENT_RECEIVERS;
      out.message = "no track: a start needs revolutions of 2 transmitters within the init window, 3 sensors seen by both";
    }
    return out;
  }
  Update(rev, &out);
  return out;
}

bool BodyTracker::Still(const ImuSample& g) {
  if (!(o_.still_window_s > 0) || !g.has_acc || !UseAcc()) return false;
  // Drop samples older than the window or out of order, then add this one.
  if (still_count_ > 0) {
    const ImuSample& last = still_ring_[(still_head_ + kStillRing - 1) % kStillRing];
    if (!(g.t > last.t)) still_count_ = 0;
  }
  still_ring_[still_head_] = g;
  still_head_ = (still_head_ + 1) % kStillRing;
  still_count_ = std::min(still_count_ + 1, kStillRing);
  int n = 0;
  double t_first = g.t;
  Vec3 lo = g.acc, hi = g.acc;
  for (int j = 0; j < still_count_; ++j) {
    const ImuSample& s = still_ring_[(still_head_ + kStillRing - 1 - j) % kStillRing];
    if (g.t - s.t > o_.still_window_s) break;
    if (s.rate.norm() > o_.still_gyro_rad_s) return false;
    if (std::fabs(s.acc.norm() - kGravity) > o_.still_acc_m_s2) return false;
    lo = lo.cwiseMin(s.acc), hi = hi.cwiseMax(s.acc);
    t_first = s.t;
    ++n;
  }
  // The window must be covered (its oldest sample near its start).
  return n >= 3 && g.t - t_first >= 0.8 * o_.still_window_s && (hi - lo).maxCoeff() <= o_.still_acc_m_s2;
}

void BodyTracker::ZeroVelocityUpdate() {
  // z = 0 = v + noise; gated like a hit (3 dof).
  Eigen::Matrix<double, 3, kN> H = Eigen::Matrix<double, 3, kN>::Zero();
  H.block<3, 3>(0, 3) = Mat3::Identity();
  const Vec3 r = -x_.v;
  const Mat3 S = P_.block<3, 3>(3, 3) + o_.still_velocity_sigma * o_.still_velocity_sigma * Mat3::Identity();
  const Eigen::LDLT<Mat3> ldlt(S);
  if (r.dot(ldlt.solve(r)) > Tracker::ChiSquareQuantile(3, o_.gate_probability)) {
    ++stats_.still_rejected;
    return;
  }
  const Eigen::Matrix<double, kN, 3> K = P_ * H.transpose() * S.inverse();
  x_ = Plus(x_, K * r);
  P_ = (MatN::Identity() - K * H) * P_;
  P_ = 0.5 * (P_ + P_.transpose());
  ++stats_.still_updates;
}

void BodyTracker::AddImu(const ImuSample& g) {
  if (!body_.imu.present || !g.rate.allFinite() || (g.has_acc && !g.acc.allFinite())) return;
  const bool still = Still(g);
  still_ = still;
  if (!tracking_ || !(g.t >= t_) || g.t - t_ > o_.max_gap_s) {
    if (g.has_acc) acc_ = g.acc, have_acc_ = true;
    return;
  }
  Predict(g.t);
  if (g.has_acc) acc_ = g.acc, have_acc_ = true;
  // z = C^T w (body frame); C' = Exp(d)C: C'^T w' = C^T (w + [w]x d + dw).
  const Vec3 z = body_.imu.R_body_imu * g.rate;
  const Vec3 r = z - x_.C.transpose() * x_.w;
  Eigen::Matrix<double, 3, kN> H = Eigen::Matrix<double, 3, kN>::Zero();
  H.block<3, 3>(0, 6) = x_.C.transpose() * so3::Hat(x_.w);
  H.block<3, 3>(0, 9) = x_.C.transpose();
  const double s2 = body_.imu.gyro_sigma_rad_s * body_.imu.gyro_sigma_rad_s;
  const Mat3 S = H * P_ * H.transpose() + s2 * Mat3::Identity();
  const Eigen::Matrix<double, kN, 3> K = P_ * H.transpose() * S.inverse();
  x_ = Plus(x_, K * r);
  P_ = (MatN::Identity() - K * H) * P_;
  P_ = 0.5 * (P_ + P_.transpose());
  ++stats_.gyro_updates;
  if (still) ZeroVelocityUpdate();
}

}  // namespace lps
