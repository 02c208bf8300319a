#include <lps_node/dispatcher.h>

#include <spdlog/spdlog.h>

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <cmath>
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
};

Dispatcher::Dispatcher(PoseSink* sink, HealthRegistry* health, int queue_depth, int max_hits, DispatchMode mode,
                       double prewarm_lead_s, double max_rate_factor)
    : sink_(sink),
      health_(health),
      depth_(queue_depth < 1 ? 1 : queue_depth),
      max_hits_(max_hits),
      mode_(mode),
      lead_ns_(prewarm_lead_s > 0 ? static_cast<int64_t>(prewarm_lead_s * 1e9 + 0.5) : 0),
      rate_factor_(max_rate_factor > 0 ? max_rate_factor : 0) {
  // Inline: a warmer thread. Worker mode: each worker warms up itself while
  // it waits for its next revolution (same thread, most likely same CPU).
  if (lead_ns_ > 0 && mode_ == DispatchMode::INLINE) warm_thread_ = std::thread([this] { WarmLoop(); });
}

Dispatcher::~Dispatcher() { Stop(); }

void Dispatcher::SetPipeline(std::unique_ptr<Pipeline> p, std::unique_ptr<Pipeline> twin) {
  const int id = p->calib().id;
  const std::string chain = p->ChainString();
  const double omega = p->calib().omega;
  const int64_t period_ns = omega > 0 ? static_cast<int64_t>(kTwoPi / omega * 1e9) : 0;
  if (lead_ns_ == 0) twin.reset();
  std::unique_ptr<Pipeline> old_twin;
  std::lock_guard<std::mutex> l(m_);
  auto it = workers_.find(id);
  if (it != workers_.end()) {
    Worker* w = it->second.get();
    {
      std::lock_guard<std::mutex> wl(w->m);
      w->pending = std::move(p);
      w->chain = chain;
      w->cv.notify_one();
    }
    std::lock_guard<std::mutex> g(w->warm_m);
    old_twin = std::move(w->twin);
    w->twin = std::move(twin);
    w->have_warm = false;
    w->period_ns.store(period_ns);
    return;  // old_twin is destroyed after the locks
  }
  auto w = std::make_unique<Worker>();
  w->id = id;
  w->Reserve(max_hits_);
  w->pending = std::move(p);
  w->twin = std::move(twin);
  w->period_ns.store(period_ns);
  w->chain = chain;
  Worker* raw = w.get();
  workers_[id] = std::move(w);
  if (mode_ == DispatchMode::WORKER) {
    raw->ring.resize(static_cast<size_t>(depth_));
    for (auto& s : raw->ring) s.hits.reserve(static_cast<size_t>(max_hits_));
    raw->thread = std::thread([this, raw] { Run(raw); });
  }
}

void Dispatcher::Remove(int id) {
  std::unique_ptr<Worker> w;
  {
    std::lock_guard<std::mutex> l(m_);
    auto it = workers_.find(id);
    if (it == workers_.end()) return;
    w = std::move(it->second);
    workers_.erase(it);
  }
  {
    std::unique_lock<std::mutex> wl(w->m);
    w->stop = true;
    w->cv.notify_one();
    // Init-capture, not [&]: clang < 16 cannot capture a structured binding (the fuzz build).
    w->idle_cv.wait(wl, [wp = w.get()] { return wp->inline_calls == 0; });
  }
  if (w->thread.joinable()) w->thread.join();
  std::lock_guard<std::mutex> g(w->warm_m);  // a warm-up of w in flight ends first
}

bool Dispatcher::Has(int id) const {
  std::lock_guard<std::mutex> l(m_);
  return workers_.count(id) != 0;
}

std::string Dispatcher::ChainOf(int id) const {
  std::lock_guard<std::mutex> l(m_);
  auto it = workers_.find(id);
  if (it == workers_.end()) return {};
  std::lock_guard<std::mutex> wl(it->second->m);
  return it->second->chain;
}

bool Dispatcher::Admit(Worker* w, int64_t now) const {
  if (rate_factor_ <= 0) return true;
  const int64_t p = w->period_ns.load(std::memory_order_relaxed);
  if (p <= 0) return true;
  if (w->tokens_ns >= 0 && now > w->tokens_ns)
    w->tokens = std::min(kRateBurst, w->tokens + rate_factor_ * static_cast<double>(now - w->tokens_ns) /
                                                     static_cast<double>(p));
  w->tokens_ns = now;
  if (w->tokens < 1) return false;
  w->tokens -= 1;
  return true;
}

void Dispatcher::CountOverRate(int id) {
  const uint64_t n = health_->OnDroppedOverRate(id);
  if (n <= 5 || n % 1000 == 0)
    spdlog::warn("transmitter {}: samples arrive faster than {} x its revolution rate; dropped one unprocessed "
                 "({} so far; node.max_rate_factor)",
                 id, rate_factor_, n);
}

bool Dispatcher::Submit(const TimingSample& s) {
  if (mode_ == DispatchMode::INLINE) return SubmitInline(s);
  const int64_t now = rate_factor_ > 0 ? SteadyNowNs() : 0;
  std::lock_guard<std::mutex> l(m_);
  auto it = workers_.find(s.transmitter_id);
  if (it == workers_.end()) return false;
  Worker* w = it->second.get();
  bool dropped = false;
  {
    std::lock_guard<std::mutex> wl(w->m);
    if (w->stop) return false;
    if (!Admit(w, now)) {
      CountOverRate(s.transmitter_id);  // health has its own lock; never takes ours
      return true;
    }
    const size_t cap = w->ring.size();
    if (w->count == cap) {  // fallen behind: the oldest queued revolution is stale
      w->head = (w->head + 1) % cap;
      --w->count;
      dropped = true;
    }
    TimingSample& slot = w->ring[(w->head + w->count) % cap];
    slot.transmitter_id = s.transmitter_id;
    slot.sweep = s.sweep;
    slot.source_stamp_ns = s.source_stamp_ns;
    slot.taken_ns = s.taken_ns;
    slot.hits.assign(s.hits.begin(), s.hits.end());
    ++w->count;
    w->cv.notify_one();
  }
  if (dropped) {
    const uint64_t n = health_->OnDropped(s.transmitter_id);
    if (n <= 5 || n % 100 == 0)
      spdlog::warn("transmitter {}: solver fell behind, dropped a stale revolution ({} dropped so far)",
                   s.transmitter_id, n);
  }
  return true;
}

bool Dispatcher::SubmitInline(const TimingSample& s) {
  Worker* w = nullptr;
  const int64_t now = rate_factor_ > 0 ? SteadyNowNs() : 0;
  {
    std::lock_guard<std::mutex> l(m_);
    auto it = workers_.find(s.transmitter_id);
    if (it == workers_.end()) return false;
    w = it->second.get();
    std::lock_guard<std::mutex> wl(w->m);
    if (w->stop) return false;
    if (!Admit(w, now)) {
      CountOverRate(s.transmitter_id);
      return true;
    }
    ++w->inline_calls;  // Remove/Stop wait for this to return to 0 before destroying w
  }
  std::unique_ptr<Pipeline> retired;
  {
    // Several DDS receive threads may deliver the same transmitter: its
    // revolutions are processed one at a time, in arrival order.
    std::lock_guard<std::mutex> pl(w->proc_m);
    {
      std::lock_guard<std::mutex> wl(w->m);
      retired = w->InstallPending();
      w->busy = true;
    }
    if (w->pipeline) Process(w, s);
  }
  {
    std::lock_guard<std::mutex> wl(w->m);
    w->busy = false;
    --w->inline_calls;
    w->idle_cv.notify_all();
  }
  return true;  // `retired` is destroyed here, outside every lock
}

bool Dispatcher::WaitIdle(std::chrono::milliseconds timeout) const {
  const auto until = std::chrono::steady_clock::now() + timeout;
  std::vector<Worker*> ws;
  {
    std::lock_guard<std::mutex> l(m_);
    for (const auto& [id, w] : workers_) ws.push_back(w.get());
  }
  for (Worker* w : ws) {
    std::unique_lock<std::mutex> wl(w->m);
    if (!w->idle_cv.wait_until(wl, until,
                               [w] { return w->stop || (w->count == 0 && !w->busy && w->inline_calls == 0); }))
      return false;
  }
  return true;
}

void Dispatcher::Stop() {
  {
    std::lock_guard<std::mutex> l(warm_cv_m_);
    warm_stop_ = true;
  }
  warm_cv_.notify_all();
  if (warm_thread_.joinable()) warm_thread_.join();
  std::map<int, std::unique_ptr<Worker>> ws;
  {
    std::lock_guard<std::mutex> l(m_);
    ws.swap(workers_);
  }
  for (auto& [id, w] : ws) {
    std::unique_lock<std::mutex> wl(w->m);
    w->stop = true;
    w->cv.notify_one();
    // Init-capture, not [&]: clang < 16 cannot capture a structured binding (the fuzz build).
    w->idle_cv.wait(wl, [wp = w.get()] { return wp->inline_calls == 0; });
  }
  for (auto& [id, w] : ws)
    if (w->thread.joinable()) w->thread.join();
}

void Dispatcher::Run(Worker* w) {
  for (;;) {
    std::unique_ptr<Pipeline> retired;
    {
      std::unique_lock<std::mutex> l(w->m);
      w->busy = false;
      w->idle_cv.notify_all();
      const auto ready = [w] { return w->stop || w->count > 0 || w->pending; };
      const int64_t a = w->last_arrival_ns.load(std::memory_order_acquire);
      const int64_t p = w->period_ns.load(std::memory_order_relaxed);
      if (lead_ns_ > 0 && a >= 0 && p > 0 && a != w->self_warmed_for && !ready()) {
        // Pre-warming: sleep until `lead` before the next revolution is due;
        // if it has not come by then, warm up, then wait for it.
        const std::chrono::steady_clock::time_point due{std::chrono::nanoseconds(a + p - lead_ns_)};
        if (!w->cv.wait_until(l, due, ready)) {
          w->self_warmed_for = a;
          l.unlock();
          {
            std::lock_guard<std::mutex> g(w->warm_m);
            const int64_t now = SteadyNowNs();
            if (now <= a + p) WarmUp(w, now);
          }
          continue;
        }
      }
      w->cv.wait(l, ready);
      if (w->stop) break;
      retired = w->InstallPending();  // chain swap between two revolutions
      if (w->count == 0) continue;
      TimingSample& slot = w->ring[w->head];
      w->work.transmitter_id = slot.transmitter_id;
      w->work.sweep = slot.sweep;
      w->work.source_stamp_ns = slot.source_stamp_ns;
      w->work.taken_ns = slot.taken_ns;
      w->work.hits.assign(slot.hits.begin(), slot.hits.end());
      w->head = (w->head + 1) % w->ring.size();
      --w->count;
      w->busy = true;
    }
    retired.reset();  // outside the lock
    Process(w, w->work);
  }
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
  w->stages.clear();
  result.hits_rejected = 0;  // set by the tracker; a chain leaves it alone
  const SolveStatus st = p.Solve(obs.data(), static_cast<int>(obs.size()), om, t_s, &result, &w->stages);
  out.status = st;
  out.chain = w->stages.empty() ? p.ChainString() : w->stages;
  if (st != SolveStatus::OK) out.message = result.message;
  if (HasPose(st)) {
    out.pose = result.pose;
    if (result.has_covariance) out.covariance = result.covariance;
    out.residual_rms_rad = result.rms_residual_rad;
    out.receivers_used = result.receivers_used;
  }
  out.hits_rejected = result.hits_rejected;
  out.solve_ns = result.solve_ns;
  sink_->Publish(out);
  health_->OnPose(work.transmitter_id, st, result.solve_ns, true, result.hits_rejected);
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

bool Dispatcher::WarmUp(Worker* w, int64_t now) {
  const bool busy = now - last_solve_end_ns_.load(std::memory_order_relaxed) < 2 * lead_ns_;
  const bool slow = w->last_solve_ns.load(std::memory_order_relaxed) > lead_ns_ / 2;
  if (busy || slow || !w->have_warm || !w->twin) return false;
  w->warm_stages.clear();
  w->twin->Solve(w->warm_obs.data(), static_cast<int>(w->warm_obs.size()), w->warm_omega, w->warm_t,
                 &w->warm_result, &w->warm_stages);
  warm_solves_.fetch_add(1, std::memory_order_relaxed);
  return true;
}

void Dispatcher::WarmLoop() {
  int pinned = -1;
  std::unique_lock<std::mutex> cl(warm_cv_m_);
  while (!warm_stop_) {
    cl.unlock();
    const int64_t now = SteadyNowNs();
    int64_t next = now + 100'000'000;  // nothing due: look again in 100 ms (new transmitters, reloads)
    Worker* pick = nullptr;
    std::unique_lock<std::mutex> wl;
    {
      std::lock_guard<std::mutex> l(m_);
      for (auto& [id, w] : workers_) {
        const int64_t a = w->last_arrival_ns.load(std::memory_order_acquire);
        const int64_t p = w->period_ns.load(std::memory_order_relaxed);
        if (a < 0 || p <= 0) continue;
        // Samples do not wake this thread: after the warm-up for the
        // revolution after `a`, look again when the one after that would be
        // due if the next sample comes on time (a + 2p - lead).
        int64_t when = a + 2 * p - lead_ns_;
        if (a != w->warmed_for) {
          const int64_t due = a + p - lead_ns_;
          if (due <= now) {
            w->warmed_for = a;  // once per revolution, whether it runs or is skipped
            if (!pick && now <= a + p) {  // one at a time; a transmitter late or silent is skipped
              pick = w.get();
              wl = std::unique_lock<std::mutex>(w->warm_m);  // held while warming: Remove/Stop wait for it
            }
          } else {
            when = due;
          }
        }
        if (when <= now) when = now + p;  // late or silent: look again a period later
        next = std::min(next, when);
      }
    }
    if (pick) {
      const int cpu = pick->last_cpu.load(std::memory_order_relaxed);
      if (cpu >= 0 && cpu != pinned) {  // warm the caches of the CPU that will likely solve next
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(cpu, &set);
        pinned = pthread_setaffinity_np(pthread_self(), sizeof(set), &set) == 0 ? cpu : -1;
      }
      WarmUp(pick, now);
      wl.unlock();
      cl.lock();
      continue;  // more may be due
    }
    cl.lock();
    if (warm_stop_) break;
    warm_cv_.wait_for(cl, std::chrono::nanoseconds(std::max<int64_t>(next - SteadyNowNs(), 0)));
  }
}

}  // namespace lps::node
