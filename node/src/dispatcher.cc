// Dispatcher: set-up, pipeline swap, removal and stop (dispatcher_worker.h
// lists the other units).
#include "dispatcher_worker.h"

#include <lps/pipeline.h>

#include <algorithm>

namespace lps::node {

Dispatcher::Dispatcher(PoseSink* sink, HealthRegistry* health, int queue_depth, int max_hits, DispatchMode mode,
                       double prewarm_lead_s, double max_rate_factor, int pool_threads)
    : sink_(sink),
      health_(health),
      depth_(queue_depth < 1 ? 1 : queue_depth),
      max_hits_(max_hits),
      mode_(mode),
      lead_ns_(prewarm_lead_s > 0 ? static_cast<int64_t>(prewarm_lead_s * 1e9 + 0.5) : 0),
      rate_factor_(max_rate_factor > 0 ? max_rate_factor : 0) {
  // Inline and pool: a warmer thread. Worker mode: each worker warms up
  // itself while it waits for its next revolution (same thread, most likely
  // same CPU).
  if (lead_ns_ > 0 && mode_ != DispatchMode::WORKER) warm_thread_ = std::thread([this] { WarmLoop(); });
  if (mode_ == DispatchMode::POOL) {
    // Default: two per core. With exactly one per core, a driver on the same
    // two cores got the larger share of the CPU (the scheduler shares it per
    // thread) and 266-3204 of 60 000 revolutions were lost at 250
    // transmitters; with four, none (bench/e2e/PROFILE.md).
    const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    const int n = pool_threads > 0 ? pool_threads : 2 * cores;
    for (int i = 0; i < n; ++i) pool_.emplace_back([this] { PoolRun(); });
  }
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
      if (mode_ == DispatchMode::POOL && !w->scheduled && !w->stop) {
        w->scheduled = true;  // installs the new pipeline now, as a worker thread would
        Schedule(w);
      }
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
  if (mode_ != DispatchMode::INLINE) {
    raw->ring.resize(static_cast<size_t>(depth_));
    for (auto& s : raw->ring) s.hits.reserve(static_cast<size_t>(max_hits_));
  }
  if (mode_ == DispatchMode::WORKER) raw->thread = std::thread([this, raw] { Run(raw); });
  if (mode_ == DispatchMode::POOL) {
    // Room on the ready list for every transmitter (set-up: may allocate).
    std::lock_guard<std::mutex> rl(ready_m_);
    if (ready_.size() < workers_.size()) {
      std::vector<Worker*> grown(workers_.size() * 2, nullptr);
      for (size_t i = 0; i < ready_count_; ++i) grown[i] = ready_[(ready_head_ + i) % ready_.size()];
      ready_.swap(grown);
      ready_head_ = 0;
    }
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
    w->idle_cv.wait(wl, [wp = w.get()] { return wp->inline_calls == 0 && !wp->scheduled; });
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
    w->idle_cv.wait(wl, [wp = w.get()] { return wp->inline_calls == 0 && !wp->scheduled; });
  }
  for (auto& [id, w] : ws)
    if (w->thread.joinable()) w->thread.join();
  // The pool last: a worker on the ready list is cleared by a pool thread.
  {
    std::lock_guard<std::mutex> rl(ready_m_);
    pool_stop_ = true;
  }
  ready_cv_.notify_all();
  for (auto& t : pool_)
    if (t.joinable()) t.join();
  pool_.clear();
}

}  // namespace lps::node
