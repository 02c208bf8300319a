#include <lps/hit_model.h>
#include <lps/lighthouse.h>
#include <lps/so3.h>
#include <lps/station_calibration.h>

#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>

namespace lps {

const char* ToString(StationCalibrationSummary::Status s) {
  switch (s) {
    case StationCalibrationSummary::Status::kOk: return "OK";
    case StationCalibrationSummary::Status::kInvalidInput: return "INVALID_INPUT";
    case StationCalibrationSummary::Status::kInsufficientData: return "INSUFFICIENT_DATA";
    case StationCalibrationSummary::Status::kNotConverged: return "NOT_CONVERGED";
  }
  return "?";
}

bool StationCalibrationOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(epoch_window_s > 0 && epoch_window_s < 0.1)) return fail("epoch_window_s must be in (0, 0.1)");
  if (!(min_epoch_spacing_s >= 0)) return fail("min_epoch_spacing_s must be >= 0");
  if (max_epochs < 10) return fail("max_epochs must be >= 10");
  if (!(max_speed_m_s > 0)) return fail("max_speed_m_s must be > 0");
  if (!(huber_sigma > 0) || !(outlier_sigma > huber_sigma)) return fail("need 0 < huber_sigma < outlier_sigma");
  if (max_iterations < 1 || num_threads < 1) return fail("max_iterations and num_threads must be >= 1");
  if (use_reference_pose) {
    if (!(reference_sigma_m > 0) || !(reference_sigma_rad > 0)) return fail("reference sigmas must be > 0");
    if (!(reference_duration_s >= 0)) return fail("reference_duration_s must be >= 0");
    if (!reference_pose.T.allFinite() || !std::isfinite(reference_time_s))
      return fail("reference pose and time must be finite");
    if (!((reference_pose.C.transpose() * reference_pose.C - Mat3::Identity()).norm() < 1e-6) ||
        !(reference_pose.C.determinant() > 0))
      return fail("reference pose's rotation must be a rotation matrix");
  }
  return true;
}

namespace {

// One raw angle of one sensor at one epoch. Parameters: the transmitter's
// rotation (quaternion x y z w, station to N) and origin, the epoch's body
// state (one block, so that the epochs form the Schur complement's
// eliminated set: rotation quaternion x y z w, position, velocity), the
// sweep's terms.
struct HitResidual {
  double angle, inv_sigma, dt;
  int sweep;
  lh2::Model model;
  Vec3 s;  // the sensor, rotated by the body's rate over dt (body frame)
  template <typename T>
  bool operator()(const T* tq, const T* tT, const T* ex, const T* terms, T* r) const {
    using V3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Eigen::Quaternion<T>> Ct(tq), Ce(ex);
    const Eigen::Map<const V3> Tt(tT), pe(ex + 4), ve(ex + 7);
    const V3 P = Ce * s.cast<T>() + pe + ve * T(dt);
    const V3 q = Ct.conjugate() * (P - Tt);
    const T th = lh2::RawAngle(q.x(), q.y(), q.z(), sweep, terms, model);
    r[0] = WrapResidual(T(angle) - th) * T(inv_sigma);
    return true;
  }
};

// The motion between two consecutive epochs a and b, dt apart:
// p_b - p_a - (v_a + v_b) dt / 2 and v_b - v_a, over what a white
// acceleration of sigma a leaves (a dt^2 / 2 and a dt).
struct LinkResidual {
  double dt, inv_sp, inv_sv;
  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    for (int k = 0; k < 3; ++k) {
      r[k] = (b[4 + k] - a[4 + k] - T(0.5 * dt) * (a[7 + k] + b[7 + k])) * T(inv_sp);
      r[3 + k] = (b[7 + k] - a[7 + k]) * T(inv_sv);
    }
    return true;
  }
};

// One epoch's pose held at a reference (the frame's gauge): position and
// rotation differences over their sigmas.
struct GaugeResidual {
  Vec3 p;
  Eigen::Quaterniond q;
  double inv_sp, inv_sr;
  template <typename T>
  bool operator()(const T* x, T* r) const {
    const Eigen::Quaternion<T> qe(x[3], x[0], x[1], x[2]);
    const Eigen::Quaternion<T> d = q.conjugate().cast<T>() * qe;
    // 2 vec(d) is the rotation vector for small d (sign-fixed by w).
    const T sgn = d.w() < T(0) ? T(-2) : T(2);
    for (int k = 0; k < 3; ++k) {
      r[k] = (x[4 + k] - T(p[k])) * T(inv_sp);
      r[3 + k] = sgn * d.vec()[k] * T(inv_sr);
    }
    return true;
  }
};

struct Epoch {
  int recording = 0;
  double t = 0;
  const AngleRevolution* rev[2] = {nullptr, nullptr};
  Vec3 w_body = Vec3::Zero();
  double x[10];  // rotation (x y z w), position, velocity
};

Vec3 GyroAt(const Lh2Input& in, const Body& body, double t) {
  if (!body.imu.present || in.imu.empty()) return Vec3::Zero();
  auto it = std::lower_bound(in.imu.begin(), in.imu.end(), t, [](const ImuSample& g, double x) { return g.t < x; });
  if (it == in.imu.end()) --it;
  if (std::abs(it->t - t) > 0.05) return Vec3::Zero();
  return body.imu.R_body_imu * it->rate;
}

}  // namespace

StationCalibrationSummary CalibrateStations(const std::vector<Lh2Input>& recordings, const Body& body,
                                            const StationCalibrationOptions& o, SiteConfig* site) {
  StationCalibrationSummary sum;
  std::string why;
  if (!o.IsValid(&why)) {
    sum.message = "options: " + why;
    return sum;
  }
  if (site->transmitters.size() < 2) {
    sum.message = "a site calibration needs at least 2 transmitters";
    return sum;
  }
  for (const auto& t : site->transmitters)
    if (t.model != FixedTransmitter::Model::kLighthouse2) {
      sum.message = "transmitter " + std::to_string(t.id) + " (line " + std::to_string(t.line) +
                    "): the station calibration models Lighthouse v2 stations only";
      return sum;
    }
  const int ref = o.use_reference_pose ? -1
                  : o.reference_transmitter >= 0 ? o.reference_transmitter
                                                 : site->transmitters[0].id;
  if (!o.use_reference_pose && !site->FindTransmitter(ref)) {
    sum.message = "reference transmitter " + std::to_string(ref) + " is not in the site";
    return sum;
  }
  // Epochs with starting values from the tracker on the configured geometry.
  std::vector<std::vector<Epoch>> per_rec(recordings.size());
  int total = 0;
  for (size_t k = 0; k < recordings.size(); ++k) {
    const Lh2Input& in = recordings[k];
    const std::vector<BodyEstimate> est = TrackBody(in, *site, body);
    const auto& revs = in.revolutions;
    double last = -1e300;
    for (size_t i = 0; i + 1 < revs.size(); ++i) {
      size_t j = i + 1;
      while (j < revs.size() && revs[j].transmitter == revs[i].transmitter && revs[j].t - revs[i].t < o.epoch_window_s)
        ++j;
      if (j >= revs.size() || revs[j].transmitter == revs[i].transmitter || revs[j].t - revs[i].t >= o.epoch_window_s)
        continue;
      Epoch e;
      e.t = 0.5 * (revs[i].t + revs[j].t);
      if (e.t - last < o.min_epoch_spacing_s) continue;
      // The tracker's estimate nearest in time that updated on enough hits
      // (a starting value: on a site that is off, the hits of a body at
      // rest disagree and few poses are OK).
      const BodyEstimate* best = nullptr;
      auto usable = [&](const BodyEstimate& b) {
        return b.has_pose && b.hits_used >= 4 && b.position_sigma_m < 0.05 &&
               (b.status == SolveStatus::OK || b.status == SolveStatus::NOT_CONVERGED);
      };
      for (size_t m = std::max<size_t>(i, 3) - 3; m < std::min(est.size(), j + 4); ++m)
        if (usable(est[m]) && (!best || std::abs(est[m].t - e.t) < std::abs(best->t - e.t))) best = &est[m];
      if (!best || std::abs(best->t - e.t) > 0.03 || best->v.norm() > o.max_speed_m_s) continue;
      const double dt = e.t - best->t;
      const Eigen::Quaterniond q(so3::Exp(best->w * dt) * best->pose.C);
      e.x[0] = q.x(), e.x[1] = q.y(), e.x[2] = q.z(), e.x[3] = q.w();
      const Vec3 p = best->pose.T + best->v * dt;
      for (int a = 0; a < 3; ++a) e.x[4 + a] = p[a], e.x[7 + a] = best->v[a];
      e.rev[0] = &revs[i];
      e.rev[1] = &revs[j];
      e.w_body = GyroAt(in, body, e.t);
      e.recording = static_cast<int>(k);
      per_rec[k].push_back(e);
      last = e.t;
    }
    total += static_cast<int>(per_rec[k].size());
  }
  if (total < 20) {
    sum.status = StationCalibrationSummary::Status::kInsufficientData;
    sum.message = "only " + std::to_string(total) +
                  " epochs with two transmitters and a tracked pose (need 20): move the body where both see it";
    return sum;
  }
  std::vector<Epoch> epochs;
  for (auto& v : per_rec)
    for (auto& e : v)
      if (static_cast<int>(epochs.size()) < o.max_epochs) epochs.push_back(e);

  // A reference pose: the configured frame moved so that the epoch nearest
  // reference_time_s is at it (the starting values of every transmitter and
  // epoch with it); that epoch is then held there.
  std::vector<Epoch*> gauge;
  Mat3 C_a = Mat3::Identity();
  Vec3 t_a = Vec3::Zero();
  if (o.use_reference_pose) {
    for (auto& e : epochs)
      if (e.recording == 0 && e.t >= o.reference_time_s && e.t <= o.reference_time_s + o.reference_duration_s)
        gauge.push_back(&e);
    if (gauge.empty()) {
      sum.status = StationCalibrationSummary::Status::kInsufficientData;
      sum.message = "no epoch of the first recording in the reference window " + std::to_string(o.reference_time_s) +
                    " s + " + std::to_string(o.reference_duration_s) +
                    " s (the body must be seen by two transmitters then)";
      return sum;
    }
    // The starting alignment from the window's middle epoch.
    const Epoch* mid = gauge[gauge.size() / 2];
    const Mat3 Ce = Eigen::Quaterniond(mid->x[3], mid->x[0], mid->x[1], mid->x[2]).normalized().toRotationMatrix();
    const Vec3 pe(mid->x[4], mid->x[5], mid->x[6]);
    C_a = o.reference_pose.C * Ce.transpose();
    t_a = o.reference_pose.T - C_a * pe;
    for (auto& e : epochs) {
      const Mat3 C = C_a * Eigen::Quaterniond(e.x[3], e.x[0], e.x[1], e.x[2]).normalized().toRotationMatrix();
      const Eigen::Quaterniond q(C);
      e.x[0] = q.x(), e.x[1] = q.y(), e.x[2] = q.z(), e.x[3] = q.w();
      const Vec3 p = C_a * Vec3(e.x[4], e.x[5], e.x[6]) + t_a, v = C_a * Vec3(e.x[7], e.x[8], e.x[9]);
      for (int k = 0; k < 3; ++k) e.x[4 + k] = p[k], e.x[7 + k] = v[k];
    }
  }

  // Parameters of the transmitters.
  struct TxParams {
    double q[4], T[3], terms[2][lh2::kTerms];
    FixedTransmitter* tx;
  };
  std::map<int, TxParams> txp;
  for (auto& t : site->transmitters) {
    TxParams p;
    const Eigen::Quaterniond q(C_a * t.pose.C);
    p.q[0] = q.x(), p.q[1] = q.y(), p.q[2] = q.z(), p.q[3] = q.w();
    const Vec3 T0 = C_a * t.pose.T + t_a;
    for (int a = 0; a < 3; ++a) p.T[a] = T0[a];
    for (int m = 0; m < 2; ++m) {
      if (t.use_factory_terms)
        lh2::ToTerms(t.lh2.sweep[m], p.terms[m]);
      else
        std::fill(p.terms[m], p.terms[m] + lh2::kTerms, 0.0);
    }
    p.tx = &t;
    txp[t.id] = p;
  }

  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  ceres::EigenQuaternionManifold quat;
  ceres::SubsetManifold terms_manifold(lh2::kTerms, {4, 5, 6});
  ceres::ProductManifold<ceres::EigenQuaternionManifold, ceres::EuclideanManifold<6>> epoch_manifold;
  ceres::HuberLoss huber(o.huber_sigma);
  struct Block {
    ceres::ResidualBlockId id;
    int tx;
    double sigma;
  };
  std::vector<Block> blocks;
  for (auto& e : epochs) {
    for (const AngleRevolution* rev : e.rev) {
      TxParams& tp = txp.at(rev->transmitter);
      for (const auto& h : rev->hits) {
        auto* f = new HitResidual;
        f->angle = h.angle;
        f->inv_sigma = 1.0 / tp.tx->sigma_rad;
        f->dt = h.t - e.t;
        f->sweep = h.sweep;
        f->model = tp.tx->angle_model;
        f->s = so3::Exp(e.w_body * f->dt) * body.sensors[h.sensor];
        auto* cost = new ceres::AutoDiffCostFunction<HitResidual, 1, 4, 3, 10, lh2::kTerms>(f);
        const auto id = problem.AddResidualBlock(cost, &huber, tp.q, tp.T, e.x, tp.terms[h.sweep]);
        blocks.push_back({id, rev->transmitter, tp.tx->sigma_rad});
      }
    }
    if (problem.HasParameterBlock(e.x)) problem.SetManifold(e.x, &epoch_manifold);
  }
  for (size_t i = 0; i + 1 < epochs.size(); ++i) {
    Epoch& a = epochs[i];
    Epoch& b = epochs[i + 1];
    const double dt = b.t - a.t;
    if (a.recording != b.recording || !(dt > 0) || dt > o.link_max_gap_s || !problem.HasParameterBlock(a.x) ||
        !problem.HasParameterBlock(b.x))
      continue;
    auto* f = new LinkResidual{dt, 2.0 / (o.link_accel_sigma * dt * dt), 1.0 / (o.link_accel_sigma * dt)};
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<LinkResidual, 6, 10, 10>(f), nullptr, a.x, b.x);
    ++sum.links;
  }
  for (Epoch* g : gauge) {
    if (!problem.HasParameterBlock(g->x)) continue;
    auto* f = new GaugeResidual{o.reference_pose.T, Eigen::Quaterniond(o.reference_pose.C).normalized(),
                                1.0 / o.reference_sigma_m, 1.0 / o.reference_sigma_rad};
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<GaugeResidual, 6, 10>(f), nullptr, g->x);
  }
  for (auto& [id, tp] : txp) {
    if (!problem.HasParameterBlock(tp.q)) continue;
    problem.SetManifold(tp.q, &quat);
    if (id == ref) {
      problem.SetParameterBlockConstant(tp.q);
      problem.SetParameterBlockConstant(tp.T);
    }
    for (int m = 0; m < 2; ++m) {
      if (!problem.HasParameterBlock(tp.terms[m])) continue;
      if (!o.estimate_factory_terms || !tp.tx->use_factory_terms)
        problem.SetParameterBlockConstant(tp.terms[m]);
      else
        problem.SetManifold(tp.terms[m], &terms_manifold);  // phase, tilt, gibmag, gibphase; curve and ogee held
    }
  }
  sum.epochs = static_cast<int>(epochs.size());
  sum.hits = static_cast<int64_t>(blocks.size());

  auto rms = [&](int tx_filter, bool unweighted) {
    double s2 = 0;
    int64_t n = 0;
    for (const auto& b : blocks) {
      if (!b.id || (tx_filter >= 0 && b.tx != tx_filter)) continue;
      double r;
      problem.EvaluateResidualBlock(b.id, false, nullptr, &r, nullptr);
      const double x = unweighted ? r * b.sigma : r;
      s2 += x * x;
      ++n;
    }
    return n ? std::sqrt(s2 / static_cast<double>(n)) : 0.0;
  };
  sum.initial_rms_rad = rms(-1, true);

  ceres::Solver::Options so;
  // The linked epochs form a banded system bordered by the transmitters'
  // blocks: sparse Cholesky.
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  so.max_num_iterations = o.max_iterations;
  so.num_threads = o.num_threads;
  so.function_tolerance = 1e-10;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary s1, s2;
  ceres::Solve(so, &problem, &s1);
  // Outliers: drop hits beyond outlier_sigma and solve again.
  for (auto& b : blocks) {
    double r;
    problem.EvaluateResidualBlock(b.id, false, nullptr, &r, nullptr);
    if (std::abs(r) > o.outlier_sigma) {
      problem.RemoveResidualBlock(b.id);
      b.id = nullptr;
      ++sum.outliers;
    }
  }
  ceres::Solve(so, &problem, &s2);
  sum.iterations = static_cast<int>(s1.iterations.size() + s2.iterations.size());
  sum.final_rms_rad = rms(-1, true);
  if (!s2.IsSolutionUsable() || s2.termination_type == ceres::NO_CONVERGENCE) {
    sum.status = StationCalibrationSummary::Status::kNotConverged;
    sum.message = "the bundle adjustment did not converge: " + s2.message;
    return sum;
  }
  // The stations' covariance in the tangent space: EigenQuaternionManifold
  // perturbs on the left by half the rotation vector about the N axes (the
  // covariance convention of types.h, up to that factor 2, applied below).
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::SPARSE_QR;
  co.num_threads = o.num_threads;
  ceres::Covariance cov(co);
  std::vector<std::pair<const double*, const double*>> pairs;
  for (auto& [id, tp] : txp)
    if (id != ref && problem.HasParameterBlock(tp.q)) {
      pairs.push_back({tp.q, tp.q});
      pairs.push_back({tp.T, tp.T});
    }
  const auto tc = std::chrono::steady_clock::now();
  const bool have_cov = o.compute_covariance && !pairs.empty() && cov.Compute(pairs, &problem);
  sum.covariance_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - tc).count();

  for (auto& [id, tp] : txp) {
    StationCalibrationSummary::Transmitter t;
    t.id = id;
    t.held = id == ref;
    FixedTransmitter& tx = *tp.tx;
    const Eigen::Quaterniond q(tp.q[3], tp.q[0], tp.q[1], tp.q[2]);
    const Mat3 C = q.normalized().toRotationMatrix();
    const Vec3 T(tp.T[0], tp.T[1], tp.T[2]);
    // From the configured pose, in the calibration's frame.
    t.moved_m = (T - (C_a * tx.pose.T + t_a)).norm();
    t.rotated_rad = RotationDistance(C, C_a * tx.pose.C);
    t.rms_rad = rms(id, true);
    for (const auto& b : blocks) t.hits += b.id && b.tx == id;
    if (have_cov && !t.held) {
      double cq[9], cT[9];
      if (cov.GetCovarianceBlockInTangentSpace(tp.q, tp.q, cq) && cov.GetCovarianceBlock(tp.T, tp.T, cT)) {
        const Eigen::Map<const Mat3> Mq(cq), MT(cT);
        // EigenQuaternionManifold's tangent is half the rotation vector.
        t.rotation_sigma_rad = 2 * std::sqrt(Eigen::SelfAdjointEigenSolver<Mat3>(Mq).eigenvalues().maxCoeff());
        t.position_sigma_m = std::sqrt(Eigen::SelfAdjointEigenSolver<Mat3>(MT).eigenvalues().maxCoeff());
      }
    }
    sum.transmitters.push_back(t);
  }
  // Write back.
  for (auto& [id, tp] : txp) {
    FixedTransmitter& tx = *tp.tx;
    const Eigen::Quaterniond q(tp.q[3], tp.q[0], tp.q[1], tp.q[2]);
    tx.pose.C = q.normalized().toRotationMatrix();
    tx.pose.T = Vec3(tp.T[0], tp.T[1], tp.T[2]);
    if (o.estimate_factory_terms && tx.use_factory_terms)
      for (int m = 0; m < 2; ++m) lh2::FromTerms(tp.terms[m], &tx.lh2.sweep[m]);
    for (const auto& t : sum.transmitters)
      if (t.id == id) {
        tx.position_sigma_m = t.position_sigma_m;
        tx.rotation_sigma_rad = t.rotation_sigma_rad;
        if (o.update_sigma && t.rms_rad > 0) tx.sigma_rad = t.rms_rad;
      }
  }
  sum.status = StationCalibrationSummary::Status::kOk;
  sum.message = s2.BriefReport();
  return sum;
}

}  // namespace lps
