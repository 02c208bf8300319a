// Health counters of the node, per node and per transmitter.
// Thread-safe (one mutex; a few updates per revolution); Snapshot() computes
// the solve-time percentiles over the last kWindow solves of each transmitter.
#pragma once

#include <lps/status.h>
#include <lps/types.h>
#include <lps_node/validator.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace lps::node {

// Rate limit for log lines on paths a peer can drive (unknown ids, duplicate
// sources, rejected samples): the first `burst` calls pass, then at most one
// per `period_ns`. Thread-safe, lock-free, allocation-free.
class LogRateLimit {
 public:
  explicit LogRateLimit(int64_t period_ns = 1'000'000'000, int burst = 5) : period_ns_(period_ns), burst_(burst) {}
  bool Allow(int64_t now_ns) {
    if (calls_.fetch_add(1, std::memory_order_relaxed) < static_cast<uint64_t>(burst_)) return true;
    int64_t next = next_ns_.load(std::memory_order_relaxed);
    return now_ns >= next && next_ns_.compare_exchange_strong(next, now_ns + period_ns_, std::memory_order_relaxed);
  }

 private:
  const int64_t period_ns_;
  const int burst_;
  std::atomic<uint64_t> calls_{0};
  std::atomic<int64_t> next_ns_{0};
};

// A receiver flagged by survey monitoring (lps::SurveyMonitor): its
// hit-angle residuals are biased beyond chance; displacement is the
// least-squares receiver move that explains them. Kept until the survey is
// refreshed (a reload that rebuilds the transmitter's pipeline).
struct SurveyFlagSnapshot {
  int transmitter_id = 0;
  int receiver_id = 0;
  Vec3 displacement = Vec3::Zero();  // m, N frame
  double statistic = 0, threshold = 0;  // chi^2 statistic over the window and the quantile it exceeded
  bool outliers = false;   // flagged for its fraction of outlier hits
  bool excluded = false;   // left out of solving (monitoring.action: exclude)
  bool measured = false;   // displacement measured at the other receivers' poses (after the flag)
  int64_t sweep = 0;       // the revolution whose solve raised it
  std::vector<int> alternatives;  // receivers whose move explains it almost as well (SurveyFlag)
  bool ambiguous = false;         // flagged without the attribution margin
};

struct TransmitterHealthSnapshot {
  int transmitter_id = 0;
  std::string chain;
  uint64_t samples_in = 0;
  uint64_t poses_out = 0;
  std::array<uint64_t, 8> poses_by_status{};                                    // index = SolveStatus
  uint64_t rejected = 0;
  std::array<uint64_t, static_cast<size_t>(RejectReason::kCount)> rejected_by{};  // index = RejectReason
  uint64_t dropped_stale = 0;
  uint64_t dropped_over_rate = 0;  // dropped unprocessed by the flood guard (NodeOptions::max_rate_factor)
  // Sweep numbers skipped between consecutive received samples: revolutions
  // lost before the node (transmitter hub, network, or the DDS reader history
  // overwritten while the node was busy). Sweep numbers come from the wire
  // and are not trusted: a sweep equal to the last one counts in
  // sweeps_repeated, one below it (transmitter restart) in sweeps_backwards,
  // and a forward jump of more than HealthRegistry::kMaxSweepGap in
  // sweep_jumps; none of these adds to sweeps_missed, and every value of the
  // int64 range is handled without overflow.
  uint64_t sweeps_missed = 0;
  uint64_t sweeps_repeated = 0, sweeps_backwards = 0, sweep_jumps = 0;
  // Samples of this id from a second DDS writer while the first is alive
  // (dropped: only the current source is used), and how many times a second
  // writer appeared (HealthRegistry::OnDuplicateSource).
  uint64_t duplicate_source_samples = 0, duplicate_sources = 0;
  uint64_t requested_deadline_missed = 0;
  uint64_t offered_deadline_missed = 0;
  // Hits the tracker's χ² gate left out (SolveResult::hits_rejected, summed
  // over the poses), and the poses that left at least one out.
  uint64_t hits_rejected = 0, revolutions_with_rejected_hits = 0;
  // Gyro samples (topic <prefix>rate, NodeCore::OnRate): received, invalid,
  // given to the tracker with their revolution, arrived after it was solved,
  // and fallen in no solved revolution (before the first, between two, or
  // pushed out of the buffer). in = rejected + used + late + unused + buffered.
  uint64_t rate_samples_in = 0, rate_samples_rejected = 0, rate_samples_used = 0, rate_samples_late = 0,
           rate_samples_unused = 0;
  int64_t solve_ns_p50 = 0, solve_ns_p90 = 0, solve_ns_p99 = 0, solve_ns_max = 0;
  std::string last_reject;
  uint64_t survey_flags = 0;                      // receivers flagged so far (survey monitoring)
  std::vector<SurveyFlagSnapshot> flagged_receivers;  // flagged now (cleared when the survey is refreshed)

  uint64_t poses(SolveStatus s) const { return poses_by_status[static_cast<size_t>(s)]; }
  uint64_t rejected_for(RejectReason r) const { return rejected_by[static_cast<size_t>(r)]; }
};

struct HealthSnapshot {
  std::string node_name;
  int64_t uptime_ns = 0;
  uint64_t samples_in = 0, poses_out = 0, rejected = 0, rejected_unknown_transmitter = 0, dropped_stale = 0;
  uint64_t dropped_over_rate = 0;
  int last_unknown_transmitter = -1;  // id of the last sample of an unconfigured transmitter
  uint64_t duplicate_source_samples = 0;
  uint64_t samples_lost_in_dds = 0, samples_rejected_in_dds = 0;  // timing reader's DDS statuses
  uint64_t sweeps_missed = 0;
  uint64_t hits_rejected = 0;  // all transmitters
  uint64_t rate_samples_in = 0, rate_samples_rejected = 0;  // all gyro samples; invalid or of unknown transmitters
  uint64_t requested_deadline_missed = 0, offered_deadline_missed = 0;
  uint64_t liveliness_lost = 0, liveliness_changes = 0;
  int alive_timing_writers = 0;
  uint64_t reloads_ok = 0, reloads_failed = 0;
  std::string last_reload;
  std::vector<TransmitterHealthSnapshot> transmitters;  // by id
  uint64_t survey_flags = 0;  // all transmitters

  // Every transmitter's flagged receivers.
  std::vector<SurveyFlagSnapshot> FlaggedReceivers() const {
    std::vector<SurveyFlagSnapshot> v;
    for (const auto& t : transmitters) v.insert(v.end(), t.flagged_receivers.begin(), t.flagged_receivers.end());
    return v;
  }

  const TransmitterHealthSnapshot* Find(int id) const {
    for (const auto& t : transmitters)
      if (t.transmitter_id == id) return &t;
    return nullptr;
  }
};

class HealthRegistry {
 public:
  static constexpr size_t kWindow = 1024;
  // Largest forward sweep step counted as lost revolutions (34 s at 30 rev/s);
  // a larger one is a discontinuity (sweep_jumps), not ~1e18 missed sweeps.
  static constexpr uint64_t kMaxSweepGap = 1024;
  explicit HealthRegistry(std::string node_name = "lps_node");

  void SetNodeName(const std::string& name);
  // Registers (or renames the chain of) a configured transmitter.
  void SetTransmitter(int id, const std::string& chain);
  void RemoveTransmitter(int id);

  // Return the count after the update (for rate-limited logging).
  // OnSample returns the sweeps missed just before this one (0 normally) and,
  // in *total, the transmitter's count so far.
  // arrival_ns (steady clock, >= 0) also restarts the transmitter's timing
  // deadline (CheckTimingDeadlines); -1 leaves it alone.
  uint64_t OnSample(int id, int64_t sweep, uint64_t* total = nullptr, int64_t arrival_ns = -1);
  uint64_t OnReject(int id, RejectReason r, const std::string& why);  // unknown id: node level only
  // A sample of configured transmitter `id` from a writer other than its
  // current source: counted (and dropped by the caller). new_source: the
  // first sample of that writer for this id. Returns the id's sample count.
  uint64_t OnDuplicateSource(int id, bool new_source);
  uint64_t OnDdsSampleLost(uint64_t n);
  uint64_t OnDdsSampleRejected(uint64_t n);
  // solved: solve_ns is a real solve; hits_rejected: the pose's SolveResult::hits_rejected.
  void OnPose(int id, SolveStatus s, int64_t solve_ns, bool solved, int hits_rejected = 0);
  uint64_t OnDropped(int id, uint64_t n = 1);
  uint64_t OnDroppedOverRate(int id);  // returns the transmitter's count
  // Gyro samples of `id` (unknown id: node level only): n received, of which
  // `rejected` invalid. Returns the id's (or the node's) rejected count.
  uint64_t OnRates(int id, uint64_t n, uint64_t rejected);
  // The dispatcher's accounting of the accepted ones (any of them may be 0).
  void OnRatesConsumed(int id, uint64_t used, uint64_t late, uint64_t unused);
  uint64_t OnRequestedDeadlineMissed(int id, uint64_t n);  // id < 0: instance unknown
  uint64_t OnOfferedDeadlineMissed(int id, uint64_t n);
  void OnLivelinessLost(uint64_t n);
  void OnLivelinessChanged(int alive_count, uint64_t changes);
  void OnReload(bool ok, const std::string& what);
  // Survey monitoring: a receiver of `id` flagged (the solver thread, rare:
  // allocates). ClearSurveyFlags: the survey was refreshed; returns how many
  // flags there were.
  // Returns false when the same flag (receiver, measured) was already there.
  bool OnSurveyFlag(const SurveyFlagSnapshot& f);
  size_t ClearSurveyFlags(int id);

  // The node's own timing deadline, in place of a DDS deadline on the timing
  // reader (whose timer Fast DDS restarts on every sample, waking its event
  // thread on the latency path: bench/README.md). A configured transmitter
  // whose last sample arrived at L (OnSample's arrival_ns) misses one
  // deadline for every whole period_ns elapsed since L, counted once, as
  // requested_deadline_missed, exactly as DDS counts them. Appends
  // (id, that transmitter's total) for every transmitter that missed one now
  // to *missed (not cleared), and returns the earliest steady time at which
  // one could next be missed (-1: no transmitter has sent a sample yet).
  int64_t CheckTimingDeadlines(int64_t now_ns, int64_t period_ns, std::vector<std::pair<int, uint64_t>>* missed);

  HealthSnapshot Snapshot() const;

 private:
  struct Tx {
    TransmitterHealthSnapshot c;
    std::vector<int64_t> window;  // ring of solve times, kWindow
    size_t next = 0, filled = 0;
    int64_t last_sweep = 0;  // of the last sample received (sweeps_missed), valid when have_sweep
    bool have_sweep = false;
    int64_t last_arrival_ns = -1;  // steady clock, of the last sample (timing deadline)
    uint64_t deadline_periods_counted = 0;  // whole periods since last_arrival_ns already counted
  };
  Tx* FindLocked(int id);

  mutable std::mutex m_;
  // Snapshot's copy of the solve-time windows, sorted outside m_ (kept and
  // reused: fresh buffers per snapshot cost page faults). Guarded by snap_m_.
  mutable std::mutex snap_m_;
  mutable std::vector<int64_t> snap_windows_;
  HealthSnapshot node_;  // node-level counters (transmitters left empty)
  std::map<int, Tx> tx_;
  int64_t start_ns_;
};

}  // namespace lps::node
