// Per-transmitter solve pipeline: a chain of solver stages, tracking, and the
// residual flag (docs/solvers.md "Beyond the papers").
//
// - Each stage is seeded by the previous successful stage's pose; the first
//   stage is seeded by the tracked pose when one is younger than
//   tracking.max_age_s (wMPS eq. 30).
// - A failed stage does not end the chain: the next stage runs with the last
//   good seed. The result is the last successful stage's.
// - The twist over the revolution is estimated from the tracking history
//   (smoothed over tracking.twist_window revolutions) and passed to the
//   stages that model motion.
// - A pose whose residual RMS exceeds residual_flag_factor * sigma gets status
//   HIGH_RESIDUAL (pose kept, flagged).
// - tracking.refine_only_when_tracked: when a tracked prediction with a twist
//   exists, only the last stage runs, seeded by the prediction (`stages` is
//   then that stage's name alone); an unflagged OK result ends there, anything
//   else runs the whole chain as above.
//
// tracking.estimator: tracker (the default): the poses come from lps::Tracker
// (docs/tracking.md), which follows the trajectory over revolutions. The
// chain runs only to seed a new track: at start-up, after a gap, after
// ResetTracking() and on a revolution the track cannot explain (a jump);
// `stages` is then e.g. "closed_form_3pt>ml_refine>tracker(init)" (or
// "tracker!LOST>closed_form_3pt>ml_refine>tracker(init)"), else "tracker".
// A receiver seen twice in one revolution is fine for the tracker (each hit
// at its own instant); the seeding chain gets its first occurrence only.
// estimator: chain: every revolution through the chain as described above.
//
// Survey monitoring (`monitoring:`, lps/survey_monitor.h): every OK pose goes
// to the transmitter's SurveyMonitor with the revolution's hits (the
// tracker's motion state, or the chain's pose and twist); with action:
// exclude, the hits of a flagged receiver are left out of every solve from
// then on (until the pipeline is rebuilt: a reload that changes its inputs).
#pragma once

#include <lps/config.h>
#include <lps/plugin_host.h>
#include <lps/solver.h>
#include <lps/survey_monitor.h>
#include <lps/tracker.h>

#include <memory>
#include <string>
#include <vector>

namespace lps {

class Pipeline {
 public:
  // Set-up (may throw nothing; returns nullptr with *error on failure, e.g. an
  // unknown solver name, listing the available ones).
  static std::unique_ptr<Pipeline> Create(const PluginHost& host, const TransmitterConfig& tx, const Config& cfg,
                                          std::string* error);

  // Hot path. `t_strobe_s` is the strobe time of the revolution in seconds
  // (any monotonic origin) for tracking. `stages` receives which stages ran,
  // e.g. "closed_form_3pt>ml_refine" or "closed_form_3pt!NOT_CONVERGED>ml_refine".
  // `rates`: optional gyro samples of the revolution (times after the strobe;
  // used by the tracker, ignored by the chain).
  SolveStatus Solve(const Observation* obs, int n, double omega, double t_strobe_s, SolveResult* out,
                    std::string* stages, const RateSample* rates = nullptr, int num_rates = 0);

  void ResetTracking() {
    history_.clear();
    if (tracker_) tracker_->Reset();
  }
  // The tracker, or nullptr with tracking.estimator: chain.
  const Tracker* tracker() const { return tracker_.get(); }
  const std::vector<std::string>& chain() const { return names_; }
  std::string ChainString() const;  // "a>b"
  const TransmitterCalibration& calib() const { return calib_; }
  // A receiver with survey: unknown (no coordinates yet; the caller leaves
  // its hits out).
  bool IsUnsurveyed(int receiver_id) const {
    for (int id : unsurveyed_)
      if (id == receiver_id) return true;
    return false;
  }
  // nullptr with monitoring.enabled: false.
  const SurveyMonitor* survey_monitor() const { return monitor_.get(); }
  SurveyMonitor* survey_monitor() { return monitor_.get(); }
  const LandmarkMap& landmarks() const { return landmarks_; }

 private:
  struct Tracked {
    double t;
    Pose pose;
  };
  // The last `capacity` tracked poses, oldest first; a fixed ring, so that
  // tracking allocates nothing after Create (a std::deque allocates and
  // frees blocks as it slides).
  class History {
   public:
    void SetCapacity(int n) { ring_.assign(static_cast<size_t>(n < 1 ? 1 : n), Tracked{}), head_ = count_ = 0; }
    void push_back(const Tracked& x) {
      const size_t cap = ring_.size();
      ring_[(head_ + count_) % cap] = x;
      if (count_ < cap)
        ++count_;
      else
        head_ = (head_ + 1) % cap;
    }
    size_t size() const { return count_; }
    bool empty() const { return count_ == 0; }
    const Tracked& operator[](size_t i) const { return ring_[(head_ + i) % ring_.size()]; }
    const Tracked& back() const { return (*this)[count_ - 1]; }
    void clear() { head_ = count_ = 0; }

   private:
    std::vector<Tracked> ring_{1};
    size_t head_ = 0, count_ = 0;
  };
  SolveStatus SolveUnmonitored(const Observation* obs, int n, double omega, double t, SolveResult* out,
                               std::string* stages, const RateSample* rates, int num_rates);
  bool TrackedPrior(double t, Pose* prior, Twist* twist) const;
  // Stage i on `in` into stage_result_ (reset first).
  SolveStatus RunStage(size_t i, const SolveInput& in);
  // The chain on one revolution (tracked prior, fallback, flag; estimator: chain).
  SolveStatus RunChain(const Observation* obs, int n, double omega, double t, SolveResult* out, std::string* stages);

  TransmitterCalibration calib_;
  LandmarkMap landmarks_;
  TrackingOptions tracking_;
  double residual_flag_factor_ = 5.0;
  std::vector<std::string> names_;
  std::vector<std::unique_ptr<Solver>> stages_;
  History history_;  // capacity tracking.twist_window
  SolveResult stage_result_;
  std::unique_ptr<Tracker> tracker_;  // estimator: tracker
  SolveResult seed_result_;
  std::vector<Observation> seed_obs_;  // the seeding chain's input (one hit pair per receiver)
  std::vector<int> unsurveyed_;             // Config::unsurveyed
  std::unique_ptr<SurveyMonitor> monitor_;  // monitoring.enabled
  std::vector<Observation> kept_obs_;      // the input without excluded receivers (reserved)
};

}  // namespace lps
