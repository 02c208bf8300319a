#include <lps/pipeline.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

namespace lps {

std::unique_ptr<Pipeline> Pipeline::Create(const PluginHost& host, const TransmitterConfig& tx, const Config& cfg,
                                           std::string* error) {
  auto p = std::unique_ptr<Pipeline>(new Pipeline());
  p->calib_ = tx.calib;
  p->landmarks_ = cfg.landmarks;
  p->unsurveyed_ = cfg.unsurveyed;
  p->tracking_ = cfg.tracking;
  p->history_.SetCapacity(cfg.tracking.twist_window);
  p->residual_flag_factor_ = cfg.residual_flag_factor;
  for (const auto& name : tx.chain) {
    auto it = tx.solver_options.find(name);
    SolverOptions opts = it != tx.solver_options.end() ? it->second : SolverOptions(name);
    std::string e;
    auto s = host.Create(name, opts, &e);
    if (!s) {
      *error = "transmitter " + std::to_string(tx.calib.id) + ": " + e;
      return nullptr;
    }
    p->names_.push_back(name);
    p->stages_.push_back(std::move(s));
  }
  for (const auto& [name, opts] : tx.solver_options) {
    bool in_chain = false;
    for (const auto& n : tx.chain) in_chain |= (n == name);
    if (!in_chain && !host.Find(name)) {
      *error = (opts.where().empty() ? std::string() : opts.where() + ": ") + "options given for unknown solver '" +
               name + "'; available: " + host.AvailableList();
      return nullptr;
    }
  }
  if (cfg.tracking.estimator == TrackingOptions::Estimator::kTracker) {
    std::string e;
    if (!cfg.tracking.tracker.IsValid(&e)) {
      *error = "transmitter " + std::to_string(tx.calib.id) + ": tracking.tracker: " + e;
      return nullptr;
    }
    p->tracker_ = std::make_unique<Tracker>(cfg.tracking.tracker);
    p->seed_result_.message.reserve(256);
    p->seed_obs_.reserve(64);
  }
  p->stage_result_.message.reserve(256);
  if (cfg.monitoring.enabled) {
    std::string e;
    if (!cfg.monitoring.IsValid(&e)) {
      *error = "monitoring." + e;
      return nullptr;
    }
    p->monitor_ = std::make_unique<SurveyMonitor>(cfg.monitoring, p->calib_, p->landmarks_);
    p->kept_obs_.reserve(4 * kMaxReceivers);
  }
  return p;
}

std::string Pipeline::ChainString() const {
  std::string s;
  for (const auto& n : names_) s += (s.empty() ? "" : ">") + n;
  return s;
}

bool Pipeline::TrackedPrior(double t, Pose* prior, Twist* twist) const {
  if (history_.empty() || tracking_.max_age_s <= 0) return false;
  const Tracked& last = history_.back();
  const double age = t - last.t;
  if (!(age >= 0 && age <= tracking_.max_age_s)) return false;
  *twist = Twist();
  // Twist from a least-squares line through the last twist_window poses
  // (position, and rotation vectors relative to the last pose). Measured on
  // the 0.2 m/s, 20 deg/s test path at 2": windows of 3, 5 and 10 give
  // 1.23, 1.28 and 1.56 x the joint bound (lag beats noise); a quadratic fit
  // over 10 was worse still (2.0 x), though best on exact data.
  const int n = static_cast<int>(history_.size());
  int first = n - 1;
  while (first > 0 && last.t - history_[first - 1].t <= tracking_.max_age_s * tracking_.twist_window) --first;
  const int m = n - first;
  if (m >= 2) {
    double x[64];
    Vec3 r[64];
    double xm = 0;
    for (int i = 0; i < m && i < 64; ++i) {
      const Tracked& h = history_[first + i];
      x[i] = h.t - last.t;
      r[i] = so3::Log(h.pose.C * last.pose.C.transpose());
      xm += x[i];
    }
    const int k = std::min(m, 64);
    xm /= k;
    double sxx = 0;
    Vec3 sxr = Vec3::Zero(), sxp = Vec3::Zero();
    for (int i = 0; i < k; ++i) {
      sxx += (x[i] - xm) * (x[i] - xm);
      sxr += (x[i] - xm) * r[i];
      sxp += (x[i] - xm) * history_[first + i].pose.T;
    }
    if (sxx > 0) {
      twist->w = sxr / sxx;
      twist->v = sxp / sxx;
    }
  }
  // Propagate the last pose to this revolution's strobe.
  *prior = Propagate(last.pose, *twist, age);
  return true;
}

SolveStatus Pipeline::RunStage(size_t i, const SolveInput& in) {
  stage_result_.status = SolveStatus::INTERNAL_ERROR;
  stage_result_.message.clear();
  stage_result_.has_twist = false;
  stage_result_.candidates = 0;
  stage_result_.iterations = 0;
  return stages_[i]->Solve(in, &stage_result_);
}

SolveStatus Pipeline::Solve(const Observation* obs, int n, double omega, double t, SolveResult* out,
                            std::string* stages, const RateSample* rates, int num_rates) {
  if (!monitor_) return SolveUnmonitored(obs, n, omega, t, out, stages, rates, num_rates);
  const Observation* all = obs;  // the monitor measures the excluded receivers too
  const int n_all = n;
  if (monitor_->any_excluded()) {
    kept_obs_.clear();
    for (int i = 0; i < n; ++i)
      if (!monitor_->IsExcluded(obs[i].receiver_id)) kept_obs_.push_back(obs[i]);
    obs = kept_obs_.data();
    n = static_cast<int>(kept_obs_.size());
  }
  const SolveStatus s = SolveUnmonitored(obs, n, omega, t, out, stages, rates, num_rates);
  if (s == SolveStatus::OK) {
    RevolutionMotion m;
    if (tracker_ && tracker_->initialized()) {
      const Tracker::State& x = tracker_->state();
      m.pose.C = x.C;
      m.pose.T = x.p;
      m.v = x.v;
      m.w = x.w;
      m.a = x.a;
      m.alpha = x.alpha;
    } else {
      m.pose = out->pose;
      if (out->has_twist) {
        m.v = out->twist.v;
        m.w = out->twist.w;
      }
    }
    monitor_->Add(all, n_all, omega, t, m);
  }
  return s;
}

SolveStatus Pipeline::SolveUnmonitored(const Observation* obs, int n, double omega, double t, SolveResult* out,
                                       std::string* stages, const RateSample* rates, int num_rates) {
  if (!tracker_) return RunChain(obs, n, omega, t, out, stages);
  const auto start = std::chrono::steady_clock::now();
  auto finish = [&]() {
    out->solve_ns =
        std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - start).count();
    return out->status;
  };
  SolveInput in;
  in.calib = &calib_;
  in.landmarks = &landmarks_;
  in.obs = obs;
  in.num_obs = n;
  in.omega = omega;
  in.rates = rates;
  in.num_rates = rates ? num_rates : 0;
  if (stages) stages->clear();
  int lost_rejected = -1;
  std::string lost_why;
  if (!tracker_->NeedsSeed(t)) {
    if (tracker_->Update(in, t, out) == Tracker::Outcome::kTracked) {
      if (stages) *stages = "tracker";
      return finish();
    }
    if (stages) *stages = "tracker!LOST>";
    lost_rejected = out->hits_rejected;
    lost_why = out->message;
    history_.clear();  // the chain's own tracked prior belongs to the lost track
  }
  // Seed a new track from the chain (one hit pair per receiver: the chain's
  // solvers reject a receiver seen twice).
  seed_obs_.clear();
  for (int i = 0; i < n; ++i) {
    bool dup = false;
    for (const auto& o : seed_obs_) dup |= o.receiver_id == obs[i].receiver_id;
    if (!dup) seed_obs_.push_back(obs[i]);
  }
  std::string* chain_stages = stages;
  std::string tmp;
  if (stages && !stages->empty()) chain_stages = &tmp;
  const SolveStatus cs =
      RunChain(seed_obs_.data(), static_cast<int>(seed_obs_.size()), omega, t, &seed_result_, chain_stages);
  if (stages && chain_stages == &tmp) *stages += tmp;
  if (!HasPose(cs)) {
    *out = seed_result_;
    tracker_->Reset();
    return finish();
  }
  tracker_->Initialize(in, t, seed_result_.pose, seed_result_.has_twist ? &seed_result_.twist : nullptr, out);
  if (stages) *stages += ">tracker(init)";
  if (lost_rejected >= 0) {
    // Re-initialised on the revolution that lost the track: never OK, say why.
    out->hits_rejected = std::max(out->hits_rejected, lost_rejected);
    if (out->status == SolveStatus::OK) out->Fail(SolveStatus::NOT_CONVERGED, "tracker: re-initialised");
    out->message = lost_why + "; re-initialised: " + out->message;
  }
  return finish();
}

SolveStatus Pipeline::RunChain(const Observation* obs, int n, double omega, double t, SolveResult* out,
                               std::string* stages) {
  const auto start = std::chrono::steady_clock::now();
  SolveInput in;
  in.calib = &calib_;
  in.landmarks = &landmarks_;
  in.obs = obs;
  in.num_obs = n;
  in.omega = omega;
  Pose prior;
  Twist twist;
  const bool tracked = TrackedPrior(t, &prior, &twist);
  const bool has_twist = tracked && history_.size() >= 2;
  if (tracked) in.prior = &prior;
  if (has_twist) in.twist = &twist;

  if (stages) stages->clear();
  const double flag_rad = residual_flag_factor_ * calib_.sigma;
  if (tracking_.refine_only_when_tracked && has_twist && stages_.size() > 1) {
    // Only the refinement, from the tracked prediction; the whole chain below
    // if it fails or would be flagged.
    if (RunStage(stages_.size() - 1, in) == SolveStatus::OK && !(stage_result_.rms_residual_rad > flag_rad)) {
      *out = stage_result_;
      if (stages) *stages = names_.back();
      history_.push_back({t, out->pose});
      out->solve_ns =
          std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - start).count();
      return out->status;
    }
  }
  bool have = false;
  bool last_stage_ok = false;
  Pose seed;
  out->status = SolveStatus::INTERNAL_ERROR;
  out->message.clear();
  for (size_t i = 0; i < stages_.size(); ++i) {
    if (have) in.prior = &seed;
    const SolveStatus s = RunStage(i, in);
    if (i + 1 == stages_.size()) last_stage_ok = HasPose(s);
    if (stages) {
      if (!stages->empty()) *stages += '>';
      *stages += names_[i];
      if (s != SolveStatus::OK) {  // e.g. closed_form_3pt!HIGH_RESIDUAL
        *stages += '!';
        *stages += ToString(s);
      }
    }
    if (HasPose(s) && !(have && s == SolveStatus::HIGH_RESIDUAL && out->status == SolveStatus::OK)) {
      // OK, or flagged (HIGH_RESIDUAL): either seeds the next stage; a flagged
      // stage never replaces an OK one.
      *out = stage_result_;
      seed = out->pose;
      have = true;
    } else if (!have) {
      *out = stage_result_;  // keep the first failure's status and message unless a later stage succeeds
    }
  }
  if (have && out->status == SolveStatus::OK && out->rms_residual_rad > flag_rad) {
    out->status = SolveStatus::HIGH_RESIDUAL;
    char buf[160];
    std::snprintf(buf, sizeof buf, "residual RMS %.3g rad is %.1f x sigma (flag above %.1f x)", out->rms_residual_rad,
                  out->rms_residual_rad / calib_.sigma, residual_flag_factor_);
    out->message = buf;
  }
  // Tracked: OK poses, and flagged poses produced by the chain's last stage
  // (the refinement). A moving transmitter's first revolutions are flagged
  // until the twist from tracking lets the stages model the motion, so those
  // refined poses must seed it; a flagged pose from an earlier stage (whose
  // refinement failed) is not trusted.
  if (have && (out->status == SolveStatus::OK || (out->status == SolveStatus::HIGH_RESIDUAL && last_stage_ok))) {
    history_.push_back({t, out->pose});  // drops the oldest beyond twist_window
  }
  out->solve_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - start).count();
  return out->status;
}

}  // namespace lps
