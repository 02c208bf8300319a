// Dispatcher's per-transmitter state (lps_node/dispatcher.h), shared by its
// units: dispatcher.cc (set-up, swap, removal, stop), dispatcher_queue.cc
// (the bounded queue, the flood guard, the worker loop: the hand-off from the
// DDS listener to a solve), dispatcher_process.cc (one revolution: timings to
// angles, the pipeline, the published pose and its health) and
// dispatcher_prewarm.cc (the twin pipelines' warm-ups). Internal: not
// installed.
#pragma once

#include <lps_node/dispatcher.h>

#include <atomic>
#include <climits>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace lps::node {

struct Dispatcher::Worker {
  int id = 0;
  std::mutex m;
  std::condition_variable cv;       // work or stop (worker mode)
  mutable std::condition_variable idle_cv;
  std::vector<TimingSample> ring;   // preallocated slots (hits reserved to max_hits), worker mode
  size_t head = 0, count = 0;
  bool busy = false, stop = false;
  // POOL mode: on the ready list or being solved by a pool thread. Only a
  // pool thread clears it; Remove and Stop wait for it to clear.
  bool scheduled = false;
  int inline_calls = 0;                // inline mode: Submit calls inside Process (guards destruction)
  double tokens = Dispatcher::kRateBurst;  // flood guard (under `m`)
  int64_t tokens_ns = -1;                  // steady time of the last refill
  std::unique_ptr<Pipeline> pipeline;  // used by the processing thread only (outside `m`)
  std::unique_ptr<Pipeline> pending;   // installed at the next revolution
  std::string chain;                   // of the newest installed pipeline
  std::thread thread;

  // Processing state, touched only by whoever runs Process: the worker
  // thread, or (inline mode) the caller of Submit holding `proc_m`.
  std::mutex proc_m;
  TimingSample work;
  std::vector<Observation> obs;
  PoseOut out;
  SolveResult result;
  std::string stages, why;
  std::unique_ptr<OmegaEstimator> omega;
  bool have_origin = false;
  int64_t origin_ns = 0;
  std::vector<RateSample> rates;  // this revolution's gyro samples (reserved: kRateBuffer)

  // Gyro buffer (Dispatcher::SubmitRates), guarded by `rate_m` (any thread
  // pushes, the processing thread pops): a ring of kRateBuffer samples in
  // increasing time.
  std::mutex rate_m;
  std::vector<TimedRate> rate_ring;
  size_t rate_head = 0, rate_count = 0;
  int64_t rate_last_ns = INT64_MIN;     // newest sample accepted
  int64_t rate_solved_to = INT64_MIN;   // end of the last revolution solved: older samples are late

  // Pre-warming (dispatcher.h). `warm_m` guards the twin and its input; the
  // processing thread only try_locks it, so a warm-up never delays a solve.
  std::mutex warm_m;
  std::unique_ptr<Pipeline> twin;
  std::vector<Observation> warm_obs;
  double warm_omega = 0, warm_t = 0;
  bool have_warm = false;
  SolveResult warm_result;
  std::string warm_stages;
  std::atomic<int64_t> period_ns{0};         // of the transmitter (calibration)
  std::atomic<int64_t> last_arrival_ns{-1};  // steady clock, when Process started the last revolution
  std::atomic<int64_t> last_solve_ns{0};     // that revolution's chain time
  std::atomic<int> last_cpu{-1};             // the CPU that solved it
  int64_t warmed_for = -1;                   // warmer thread (under m_): the arrival it has warmed after
  int64_t self_warmed_for = -1;              // worker mode, worker thread: the same

  void Reserve(int max_hits) {
    warm_obs.reserve(static_cast<size_t>(max_hits));
    warm_result.message.reserve(256);
    warm_stages.reserve(256);
    work.hits.reserve(static_cast<size_t>(max_hits));
    obs.reserve(static_cast<size_t>(max_hits));
    out.message.reserve(256);
    out.chain.reserve(256);
    result.message.reserve(256);
    stages.reserve(256);
    why.reserve(256);
    rates.reserve(Dispatcher::kRateBuffer);
    rate_ring.resize(Dispatcher::kRateBuffer);
  }
  // Under `m`: the pending pipeline (if any) becomes current; returns the
  // retired one, to be destroyed outside the lock.
  std::unique_ptr<Pipeline> InstallPending() {
    if (!pending) return nullptr;
    std::unique_ptr<Pipeline> retired = std::move(pipeline);
    pipeline = std::move(pending);
    const auto& cal = pipeline->calib();
    omega = std::make_unique<OmegaEstimator>(cal.omega, cal.omega_tolerance);
    have_origin = false;
    return retired;
  }
  // Under `m`, with count > 0: the oldest queued revolution into `work`
  // (copied: the slot is free for the listener again), and busy.
  void TakeNext() {
    const TimingSample& slot = ring[head];
    work.transmitter_id = slot.transmitter_id;
    work.sweep = slot.sweep;
    work.source_stamp_ns = slot.source_stamp_ns;
    work.taken_ns = slot.taken_ns;
    work.hits.assign(slot.hits.begin(), slot.hits.end());
    head = (head + 1) % ring.size();
    --count;
    busy = true;
  }
};

}  // namespace lps::node
