#include <lps/model.h>
#include <lps/pipeline.h>
#include <lps/solver.h>
#include <lps/timing.h>
#include <lps/track_eval.h>

#include <Eigen/Cholesky>

#include <cmath>
#include <limits>
#include <memory>

namespace lps {

bool TrackEvalOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* m) {
    if (error) *error = std::string("TrackEvalOptions: ") + m;
    return false;
  };
  if (!(warmup_s >= 0)) return fail("warmup_s must be >= 0");
  if (revolutions < 0) return fail("revolutions must be >= 0 (0 = the scenario's duration)");
  if (!(chi2_gate > 0)) return fail("chi2_gate must be > 0");
  if (!(wrong_pos_m > 0) || !(wrong_rot_rad > 0)) return fail("wrong_pos_m and wrong_rot_rad must be > 0");
  if (transmitter_index < 0) return fail("transmitter_index must be >= 0");
  if (!(gyro_rate_hz >= 0 && gyro_rate_hz <= 10000)) return fail("gyro_rate_hz must be in [0, 10000]");
  if (!(gyro_sigma >= 0) || !(std::fabs(gyro_bias) < 1)) return fail("gyro_sigma must be >= 0, |gyro_bias| < 1");
  return true;
}

Vec6 PoseError(const Pose& est, const Pose& truth) {
  Vec6 e;
  e.head<3>() = est.T - truth.T;
  e.tail<3>() = so3::Log(est.C * truth.C.transpose());
  return e;
}

namespace {

struct Pass {
  std::vector<TrackRecord> records;
};

bool RunPass(const PluginHost& host, const Config& cfg, const TransmitterConfig& tx, const MotionScenario& sc,
             const SimOptions& so, const TrackEvalOptions& opt, bool with_crb, Pass* pass, std::string* chain,
             std::string* error) {
  const TransmitterCalibration& cal = tx.calib;
  const std::vector<SimRevolution> revs = SimulateScenario(sc, cal, cfg.landmarks, &so, opt.revolutions);
  std::unique_ptr<Pipeline> pipe = Pipeline::Create(host, tx, cfg, error);
  if (!pipe) return false;
  if (chain) *chain = pipe->ChainString();
  OmegaEstimator omega_est(cal.omega, cal.omega_tolerance);
  std::vector<bool> restarted(sc.events.size(), false);
  std::vector<Observation> obs;
  std::vector<Vec3> pts;
  std::vector<RateSample> rates;
  std::vector<TimedRate> gyro;
  if (opt.gyro_rate_hz > 0 && !revs.empty()) {
    // Noise-free passes (sigma 0) get an exact gyro too.
    GyroSimOptions go;
    go.rate_hz = opt.gyro_rate_hz;
    go.sigma = so.sigma > 0 ? opt.gyro_sigma : 0.0;
    go.bias = so.sigma > 0 ? opt.gyro_bias : 0.0;
    go.seed = so.seed;
    gyro = SimulateGyro(sc.trajectory, static_cast<double>(revs.front().t0 - so.start_ns) * 1e-9,
                        static_cast<double>(revs.back().t0 - so.start_ns) * 1e-9 + 2 * kTwoPi / cal.omega,
                        so.start_ns, go);
  }
  size_t next_rate = 0;
  SolveResult r;
  r.message.reserve(256);
  for (const SimRevolution& rev : revs) {
    const double t = static_cast<double>(rev.t0 - so.start_ns) * 1e-9;
    for (size_t i = 0; i < sc.events.size(); ++i) {
      if (sc.events[i].type != ScenarioEventType::kColdStart || restarted[i] || t < sc.events[i].t_s - 1e-6) continue;
      restarted[i] = true;
      pipe = Pipeline::Create(host, tx, cfg, error);  // as after a node restart: no state kept
      if (!pipe) return false;
      omega_est.Reset();
    }
    const double omega = omega_est.Update(rev.t0);
    obs.clear();
    pts.clear();
    for (const TimingHit& h : rev.hits) {
      const Landmark* lm = cfg.landmarks.Find(h.receiver_id);
      Observation o;
      std::string e;
      if (!lm || !TimingToAngles(h, omega, &o.theta[0], &o.theta[1], &e)) continue;
      o.receiver_id = h.receiver_id;
      o.landmark = lm->p;
      obs.push_back(o);
      bool seen = false;
      for (const auto& p : pts) seen |= (p - lm->p).norm() == 0.0;
      if (!seen) pts.push_back(lm->p);
    }
    TrackRecord rec;
    rec.index = rev.sweep;
    rec.t_s = t;
    rec.scored = t >= opt.warmup_s - 1e-9;
    rec.receivers = static_cast<int>(obs.size());
    rates.clear();
    {
      // This revolution's samples: [t0, t0 + one period).
      const int64_t t_end = rev.t0 + static_cast<int64_t>(std::llround(kTwoPi / cal.omega * 1e9));
      while (next_rate < gyro.size() && gyro[next_rate].t_ns < rev.t0) ++next_rate;
      for (size_t k = next_rate; k < gyro.size() && gyro[k].t_ns < t_end; ++k) {
        RateSample g;
        g.t = static_cast<double>(gyro[k].t_ns - rev.t0) * 1e-9;
        g.w = gyro[k].w;
        rates.push_back(g);
      }
    }
    rec.status = pipe->Solve(obs.data(), static_cast<int>(obs.size()), omega, t, &r, nullptr,
                             rates.empty() ? nullptr : rates.data(), static_cast<int>(rates.size()));
    rec.nees = std::numeric_limits<double>::quiet_NaN();
    if (HasPose(rec.status)) {
      rec.error = PoseError(r.pose, rev.truth);
      rec.has_covariance = r.has_covariance;
      rec.covariance = r.covariance;
      if (r.has_covariance) {
        const Eigen::LDLT<Mat6> ldlt(r.covariance);
        if (ldlt.info() == Eigen::Success && ldlt.isPositive()) {
          const Vec6 x = ldlt.solve(rec.error);
          rec.nees = rec.error.dot(x);
        } else {
          rec.nees = std::numeric_limits<double>::infinity();
        }
      }
    }
    if (with_crb)
      rec.crb_ok = PoseCovariance(cal, rev.truth, pts.data(), static_cast<int>(pts.size()), so.sigma, &rec.crb);
    pass->records.push_back(rec);
  }
  return true;
}

bool Wrong(const TrackRecord& r, const TrackEvalOptions& opt) {
  return r.error.head<3>().norm() > opt.wrong_pos_m || r.error.tail<3>().norm() > opt.wrong_rot_rad;
}

// Revolutions from `from` (a record index) to the first OK pose; -1 if none.
int FirstOk(const std::vector<TrackRecord>& recs, size_t from, size_t* at) {
  for (size_t k = from; k < recs.size(); ++k)
    if (recs[k].status == SolveStatus::OK) {
      *at = k;
      return static_cast<int>(k - from);
    }
  return -1;
}

}  // namespace

bool EvaluateTracking(const PluginHost& host, const Config& cfg, const MotionScenario& sc,
                      const TrackEvalOptions& opt, TrackEvalResult* out, std::string* error) {
  if (!opt.IsValid(error)) return false;
  if (opt.transmitter_index >= static_cast<int>(cfg.transmitters.size())) {
    if (error) *error = "transmitter index " + std::to_string(opt.transmitter_index) + " is not in " + cfg.path;
    return false;
  }
  if (!sc.trajectory) {
    if (error) *error = "scenario '" + sc.name + "' has no trajectory";
    return false;
  }
  const TransmitterConfig& tx = cfg.transmitters[opt.transmitter_index];
  *out = TrackEvalResult();
  out->scenario = sc.name;
  out->description = sc.description;
  Pass pass;
  if (!RunPass(host, cfg, tx, sc, sc.sim, opt, true, &pass, &out->chain, error)) return false;
  const auto& recs = pass.records;
  out->revolutions = static_cast<int>(recs.size());

  double sp = 0, sr = 0, cp = 0, cr = 0, snees = 0, np = 0, nr = 0;
  int n_err = 0, n_nees = 0, gate = 0;
  for (const TrackRecord& r : recs) {
    if (!r.scored) continue;
    ++out->scored;
    if (r.status == SolveStatus::HIGH_RESIDUAL) ++out->with_pose_not_ok;
    if (r.status != SolveStatus::OK) continue;
    ++out->ok;
    const double ep = r.error.head<3>().norm(), er = r.error.tail<3>().norm();
    out->worst_pos_m = std::max(out->worst_pos_m, ep);
    if (Wrong(r, opt)) ++out->wrong;
    if (r.crb_ok) {
      sp += ep * ep, sr += er * er;
      const double tp = r.crb.topLeftCorner<3, 3>().trace(), tr = r.crb.bottomRightCorner<3, 3>().trace();
      cp += tp, cr += tr;
      np += ep * ep / tp, nr += er * er / tr;
      ++n_err;
    }
    if (r.has_covariance && !std::isnan(r.nees)) {
      snees += r.nees;
      ++n_nees;
      gate += r.nees > opt.chi2_gate;
    } else {
      ++out->no_covariance;
    }
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  out->ok_fraction = out->scored ? static_cast<double>(out->ok) / out->scored : nan;
  out->pos_rmse_m = n_err ? std::sqrt(sp / n_err) : nan;
  out->rot_rmse_rad = n_err ? std::sqrt(sr / n_err) : nan;
  out->pos_crb_m = n_err ? std::sqrt(cp / n_err) : nan;
  out->rot_crb_rad = n_err ? std::sqrt(cr / n_err) : nan;
  out->pos_ratio = out->pos_rmse_m / out->pos_crb_m;
  out->rot_ratio = out->rot_rmse_rad / out->rot_crb_rad;
  out->pos_ratio_per_rev = n_err ? std::sqrt(np / n_err) : nan;
  out->rot_ratio_per_rev = n_err ? std::sqrt(nr / n_err) : nan;
  out->mean_nees = n_nees ? snees / n_nees : nan;
  out->gate_fraction = n_nees ? static_cast<double>(gate) / n_nees : nan;

  size_t at = 0;
  out->first_ok = FirstOk(recs, 0, &at);
  for (const ScenarioEvent& e : sc.events) {
    EventOutcome eo;
    eo.type = e.type;
    eo.t_s = e.t_s;
    const double t_first = e.type == ScenarioEventType::kGap ? e.t_s + e.duration_s : e.t_s;
    size_t from = 0;
    while (from < recs.size() && recs[from].t_s < t_first - 1e-6) ++from;
    eo.first_ok = FirstOk(recs, from, &at);
    if (eo.first_ok >= 0) {
      eo.first_ok_wrong = Wrong(recs[at], opt);
      eo.first_ok_error_m = recs[at].error.head<3>().norm();
    }
    out->events.push_back(eo);
  }

  if (opt.noise_free_pass) {
    SimOptions so = sc.sim;
    so.sigma = 0;
    so.outlier_probability = 0;
    Pass nf;
    if (!RunPass(host, cfg, tx, sc, so, opt, false, &nf, nullptr, error)) return false;
    double s2 = 0, r2 = 0;
    int n = 0;
    for (const TrackRecord& r : nf.records) {
      if (!r.scored || r.status != SolveStatus::OK) continue;
      s2 += r.error.head<3>().squaredNorm();
      r2 += r.error.tail<3>().squaredNorm();
      ++n;
    }
    if (n) {
      out->noise_free_pos_rms_mm = 1e3 * std::sqrt(s2 / n);
      out->noise_free_rot_rms_rad = std::sqrt(r2 / n);
    }
  }
  if (opt.keep_records) out->records = std::move(pass.records);
  return true;
}

}  // namespace lps
