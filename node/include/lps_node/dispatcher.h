// From a received timing sample to a published pose, per transmitter: turn
// timings into angles (OmegaEstimator, TimingToAngles), run the
// transmitter's Pipeline, publish. Two modes (node.dispatch):
//
//  - WORKER (default): the DDS listener only copies the sample into a bounded
//    ring of preallocated slots and one worker thread per transmitter solves.
//    When a transmitter falls behind, its oldest queued revolution is dropped
//    and counted (HealthRegistry::OnDropped) rather than queued without
//    bound. Transmitters are solved in parallel; the hand-off costs a thread
//    wake-up per revolution.
//  - INLINE: Submit solves in the calling (DDS listener) thread. No hand-off
//    and no queue (nothing is dropped: a slow solve delays the reception of
//    the next samples instead, and DDS history absorbs them), and every
//    transmitter is solved on the DDS receive thread(s), so one core at most.
//    For few transmitters and the lowest latency.
//  - POOL: the listener queues as in WORKER mode, and a fixed pool of solver
//    threads (two per core by default, node.pool_threads) serves every
//    transmitter: a transmitter with queued revolutions is on a ready list
//    once, and one pool thread at a time solves its revolutions, in order.
//    For many transmitters: no thread per transmitter, and a thread that
//    finds more work does not sleep (bench/e2e/PROFILE.md).
//
// A pipeline swapped in with SetPipeline is used from the next revolution on.
//
// Pre-warming (node.prewarm_lead_s > 0): at 30 Hz every revolution finds the
// solver's code and data evicted from the caches, and the cold solve takes
// ~3x the back-to-back time (bench/README.md, PipelineAtRate). A warmer thread
// then runs each transmitter's twin pipeline (same chain, its own state) on
// the transmitter's previous revolution `lead` before the next one is due,
// on the CPU that solved last (inline and pool modes; in worker mode each
// worker warms up itself while it waits). The twin sees every revolution once, in order,
// so its tracking follows the real one. A warm-up is skipped when another
// solve ran within 2 x lead (the caches are warm anyway: many transmitters),
// when the chain's last solve took longer than lead / 2, or when the
// transmitter is silent. The twins never publish and never touch health.
#pragma once

#include <lps/pipeline.h>
#include <lps_node/health.h>
#include <lps_node/node_options.h>
#include <lps_node/sample.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

namespace lps::node {

class Dispatcher {
 public:
  // max_rate_factor > 0: the flood guard (NodeOptions::max_rate_factor).
  Dispatcher(PoseSink* sink, HealthRegistry* health, int queue_depth, int max_hits,
             DispatchMode mode = DispatchMode::WORKER, double prewarm_lead_s = 0, double max_rate_factor = 0,
             int pool_threads = 0);
  // POOL mode: the number of solver threads (0 in the other modes).
  int pool_threads() const { return static_cast<int>(pool_.size()); }
  // Flood guard: a token bucket per transmitter, refilled at max_rate_factor
  // x its revolution rate, holding at most this many samples.
  static constexpr double kRateBurst = 32;
  ~Dispatcher();
  Dispatcher(const Dispatcher&) = delete;
  Dispatcher& operator=(const Dispatcher&) = delete;

  // Set-up (start or reload): installs the pipeline of its transmitter,
  // starting a worker for a new transmitter. Tracking restarts with the new
  // pipeline; the swap happens between two revolutions. `twin` (the same
  // chain built again) is what the warmer runs; without it (or with
  // prewarm_lead_s = 0) the transmitter is not pre-warmed.
  void SetPipeline(std::unique_ptr<Pipeline> p, std::unique_ptr<Pipeline> twin = nullptr);
  bool prewarming() const { return lead_ns_ > 0; }
  // Warm-up solves run so far (all transmitters).
  uint64_t prewarm_solves() const { return warm_solves_.load(); }
  void Remove(int transmitter_id);
  bool Has(int transmitter_id) const;
  // Chain of the pipeline the next revolution of `id` will use ("" if none).
  std::string ChainOf(int transmitter_id) const;

  // Listener thread. WORKER: queues a copy of the sample; never blocks on a
  // solve. INLINE: solves and publishes before returning. False when the
  // transmitter has no pipeline.
  bool Submit(const TimingSample& s);

  // Gyro samples of a transmitter (NodeCore::OnRate has checked each one:
  // finite, plausible, inside the hub time range). Kept in a bounded buffer
  // (kRateBuffer, oldest out first) until the revolution they fall in,
  // [t0, t0 + one period), is solved: Process hands them to the pipeline.
  // Counted in health: a sample not after the transmitter's previous one as
  // rejected, one older than the end of the last solved revolution as late.
  // Any thread; no allocation. False when the transmitter has no pipeline.
  static constexpr size_t kRateBuffer = 512;
  bool SubmitRates(int transmitter_id, const TimedRate* r, size_t n);

  // Waits until every queue is empty and no worker is busy (tests, shutdown).
  bool WaitIdle(std::chrono::milliseconds timeout) const;
  // Stops and joins every worker (queued revolutions are discarded).
  void Stop();

 private:
  struct Worker;
  void Run(Worker* w);
  void PoolRun();
  // POOL: puts w on the ready list (the caller has set w->scheduled under w->m).
  void Schedule(Worker* w);
  void Process(Worker* w, const TimingSample& s);
  // New flags of a pipeline's survey monitor: health and the log.
  void ReportSurveyFlags(SurveyMonitor* mon, const TimingSample& work);
  bool SubmitInline(const TimingSample& s);
  // Moves the buffered gyro samples of [t0, t_end) into w->rates (when `use`:
  // the pipeline tracks) and drops older ones; counts them in health.
  void TakeRates(Worker* w, int64_t t0, int64_t t_end, bool use);
  void WarmLoop();
  // Runs w's twin on its last revolution unless skipped (dispatcher.h);
  // the caller holds w->warm_m. True if it ran.
  bool WarmUp(Worker* w, int64_t now_ns);
  // Under w->m: whether the flood guard lets this sample through (takes a token).
  bool Admit(Worker* w, int64_t now_ns) const;
  void CountOverRate(int id);

  PoseSink* sink_;
  HealthRegistry* health_;
  int depth_, max_hits_;
  DispatchMode mode_;
  mutable std::mutex m_;  // guards workers_ (the map, not the workers' queues)
  std::map<int, std::unique_ptr<Worker>> workers_;

  const int64_t lead_ns_;
  const double rate_factor_;
  std::atomic<int64_t> last_solve_end_ns_{0};
  std::atomic<uint64_t> warm_solves_{0};
  std::mutex warm_cv_m_;
  std::condition_variable warm_cv_;
  bool warm_stop_ = false;
  std::thread warm_thread_;

  // POOL mode: the ready list, a ring with room for every transmitter (each
  // is on it at most once: Worker::scheduled), and the solver threads.
  std::mutex ready_m_;
  std::condition_variable ready_cv_;
  std::vector<Worker*> ready_;
  size_t ready_head_ = 0, ready_count_ = 0;
  bool pool_stop_ = false;
  std::vector<std::thread> pool_;
};

}  // namespace lps::node
