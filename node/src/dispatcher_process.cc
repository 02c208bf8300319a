// Dispatcher: processing one revolution (timings to angles, the pipeline,
// the published pose, health).
#include "dispatcher_worker.h"

#include <sched.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <string>

namespace lps::node {

void Dispatcher::TakeRates(Worker* w, int64_t t0, int64_t t_end, bool use) {
  w->rates.clear();
  uint64_t used = 0, unused = 0;
  {
    std::lock_guard<std::mutex> rl(w->rate_m);
    const size_t cap = w->rate_ring.size();
    while (w->rate_count > 0) {
      const TimedRate& g = w->rate_ring[w->rate_head];
      if (g.t_ns >= t_end) break;  // a later revolution's
      if (g.t_ns >= t0 && use) {
        RateSample r;
        r.t = 1e-9 * static_cast<double>(g.t_ns - t0);
        r.w = g.w;
        w->rates.push_back(r);  // reserved: kRateBuffer
        ++used;
      } else {
        ++unused;  // before this revolution (none solved then), or a chain (no rate input)
      }
      w->rate_head = (w->rate_head + 1) % cap;
      --w->rate_count;
    }
    // Late from now on: what falls before this revolution's end, less 1 us
    // (the end is t0 + the measured period, which can pass the next strobe by
    // a nanosecond of rounding: a sample at that strobe is the next one's).
    w->rate_solved_to = std::max(w->rate_solved_to, t_end - 1000);
  }
  if (used || unused) health_->OnRatesConsumed(w->id, used, 0, unused);
}

namespace {
// "; or receiver 4, 3 (their moves explain it almost as well)" for a flag
// with alternatives; "ambiguous" when raised without the attribution margin.
std::string AlternativesText(const SurveyFlag& f) {
  if (f.alternative_count == 0) return "";
  std::string s = f.ambiguous ? "; ambiguous: or receiver " : "; or receiver ";
  for (int q = 0; q < f.alternative_count; ++q) s += (q ? ", " : "") + std::to_string(f.alternatives[q]);
  return s + " (their moves explain the bias almost as well)";
}
}  // namespace

void Dispatcher::ReportSurveyFlags(SurveyMonitor* mon, const TimingSample& work) {
  // Rare (at most once per receiver until the survey is refreshed): logs and
  // allocates.
  const auto snapshot = [&work](const SurveyFlag& f, bool measured) {
    SurveyFlagSnapshot s;
    s.transmitter_id = work.transmitter_id;
    s.receiver_id = f.receiver_id;
    s.displacement = f.displacement;
    s.statistic = f.statistic;
    s.threshold = f.threshold;
    s.outliers = f.outliers;
    s.excluded = f.excluded;
    s.measured = measured;
    s.sweep = work.sweep;
    s.alternatives.assign(f.alternatives.begin(), f.alternatives.begin() + f.alternative_count);
    s.ambiguous = f.ambiguous;
    return s;
  };
  for (size_t i = 0; i < mon->flags().size(); ++i) {
    const SurveyFlag& f = mon->flags()[i];
    if (i < mon->reported() && !f.measured) continue;  // reported, and nothing new
    if (i < mon->reported()) {
      // Measured since: the displacement at the poses of the other receivers.
      if (health_->OnSurveyFlag(snapshot(f, true)))
        spdlog::warn("transmitter {} receiver {}: survey monitoring: displacement measured at the other receivers' "
                     "poses: ({:.3f}, {:.3f}, {:.3f}) mm",
                     work.transmitter_id, f.receiver_id, 1e3 * f.displacement.x(), 1e3 * f.displacement.y(),
                     1e3 * f.displacement.z());
      continue;
    }
    health_->OnSurveyFlag(snapshot(f, false));
    if (f.outliers)
      spdlog::warn("transmitter {} receiver {}: survey monitoring: {:.0f} % of its last {} hits beyond {} sigma "
                   "(moved far, or broken); displacement fitted to every hit ({:.2f}, {:.2f}, {:.2f}) mm; {}",
                   work.transmitter_id, f.receiver_id, 100 * f.outlier_fraction, f.hits,
                   mon->options().outlier_sigma, 1e3 * f.displacement.x(), 1e3 * f.displacement.y(),
                   1e3 * f.displacement.z(),
                   f.excluded ? "excluded from solving until the survey is refreshed (reload)" : "still used (action: report)");
    else
      spdlog::warn("transmitter {} receiver {}: survey monitoring: residuals biased beyond chance (chi2 {:.1f} > {:.1f}, "
                   "{} dof, {} hits over {} s): displacement ({:.3f}, {:.3f}, {:.3f}) mm; {}{}",
                   work.transmitter_id, f.receiver_id, f.statistic, f.threshold, f.dof, f.hits,
                   mon->options().window_s, 1e3 * f.displacement.x(), 1e3 * f.displacement.y(),
                   1e3 * f.displacement.z(),
                   f.excluded ? "excluded from solving until the survey is refreshed (reload)" : "still used (action: report)",
                   AlternativesText(f));
  }
  mon->MarkReported();
}

void Dispatcher::Process(Worker* w, const TimingSample& work) {
  const int64_t t_in = lead_ns_ > 0 ? SteadyNowNs() : 0;
  Pipeline& p = *w->pipeline;
  PoseOut& out = w->out;
  SolveResult& result = w->result;
  std::vector<Observation>& obs = w->obs;
  std::string& why = w->why;
  out.transmitter_id = work.transmitter_id;
  out.sweep = work.sweep;
  out.source_stamp_ns = work.source_stamp_ns;
  out.taken_ns = work.taken_ns;
  out.t0_ns = work.hits.empty() ? 0 : work.hits[0].t0;
  out.covariance.setZero();
  out.pose = Pose();
  out.residual_rms_rad = 0;
  out.receivers_used = 0;
  out.hits_rejected = 0;
  out.solve_ns = 0;
  out.message.clear();
  out.last_hit_ns = 0;
  out.has_twist = false;

  const double om = work.hits.empty() ? p.calib().omega : w->omega->Update(work.hits[0].t0);
  obs.clear();
  RejectReason bad = RejectReason::NONE;
  // The solvers divide by omega: it must be finite, > 0 and within the
  // calibration's tolerance of nominal (OmegaEstimator guarantees it from a
  // valid calibration; checked here so that no solver ever sees another).
  const double nominal = p.calib().omega;
  if (!(std::isfinite(om) && om > 0 && std::fabs(om / nominal - 1.0) <= p.calib().omega_tolerance + 1e-12)) {
    why = "rotor speed " + std::to_string(om) + " rad/s is not finite, not > 0 or outside the tolerance of nominal";
    bad = RejectReason::BAD_TIMESTAMP;
  }
  for (size_t i = 0; bad == RejectReason::NONE && i < work.hits.size(); ++i) {
    const TimingHit& h = work.hits[i];
    Observation o;
    o.receiver_id = h.receiver_id;
    const Landmark* lm = p.landmarks().Find(h.receiver_id);
    if (!lm && p.IsUnsurveyed(h.receiver_id)) continue;  // survey: unknown: not located yet (lps_calibrate)
    if (!lm) {
      why = "UNKNOWN_RECEIVER: receiver " + std::to_string(h.receiver_id) + " is not in the landmark map";
      bad = RejectReason::UNKNOWN_RECEIVER;
      break;
    }
    o.landmark = lm->p;
    if (!TimingToAngles(h, om, &o.theta[0], &o.theta[1], &why)) {
      bad = RejectReason::TIME_OUT_OF_RANGE;
      break;
    }
    obs.push_back(o);
    out.last_hit_ns = std::max({out.last_hit_ns, h.t1, h.t2});
  }
  if (bad != RejectReason::NONE) {
    out.status = SolveStatus::INVALID_INPUT;
    out.message = why;
    out.chain = p.ChainString();
    sink_->Publish(out);
    health_->OnReject(work.transmitter_id, bad, why);
    health_->OnPose(work.transmitter_id, out.status, 0, false);
    return;
  }
  if (!w->have_origin && !work.hits.empty()) {
    w->origin_ns = work.hits[0].t0;
    w->have_origin = true;
  }
  const double t_s = w->have_origin ? 1e-9 * static_cast<double>(out.t0_ns - w->origin_ns) : 0.0;
  TakeRates(w, out.t0_ns, out.t0_ns + static_cast<int64_t>(std::llround(kTwoPi / om * 1e9)), p.tracker() != nullptr);
  w->stages.clear();
  result.hits_rejected = 0;  // set by the tracker; a chain leaves it alone
  result.has_twist = false;
  const SolveStatus st = p.Solve(obs.data(), static_cast<int>(obs.size()), om, t_s, &result, &w->stages,
                                 w->rates.empty() ? nullptr : w->rates.data(), static_cast<int>(w->rates.size()));
  out.status = st;
  out.chain = w->stages.empty() ? p.ChainString() : w->stages;
  if (st != SolveStatus::OK) out.message = result.message;
  if (HasPose(st)) {
    out.pose = result.pose;
    if (result.has_covariance) out.covariance = result.covariance;
    out.residual_rms_rad = result.rms_residual_rad;
    out.receivers_used = result.receivers_used;
    out.has_twist = result.has_twist;
    out.twist = result.twist;
    out.twist_covariance = result.twist_covariance;
  }
  out.hits_rejected = result.hits_rejected;
  out.solve_ns = result.solve_ns;
  sink_->Publish(out);
  health_->OnPose(work.transmitter_id, st, result.solve_ns, true, result.hits_rejected);
  if (SurveyMonitor* mon = p.survey_monitor(); mon && mon->Unreported()) ReportSurveyFlags(mon, work);
  if (lead_ns_ > 0) {
    // The input of the next warm-up (the twin follows this revolution).
    w->last_solve_ns.store(result.solve_ns, std::memory_order_relaxed);
    w->last_cpu.store(sched_getcpu(), std::memory_order_relaxed);
    if (w->warm_m.try_lock()) {
      w->warm_obs.assign(obs.begin(), obs.end());
      w->warm_omega = om;
      w->warm_t = t_s;
      w->have_warm = true;
      w->warm_m.unlock();
    }
    w->last_arrival_ns.store(t_in, std::memory_order_release);
    last_solve_end_ns_.store(SteadyNowNs(), std::memory_order_relaxed);
  }
}

}  // namespace lps::node
