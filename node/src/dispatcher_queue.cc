// Dispatcher: queueing. The flood guard, the bounded ring of each worker
// (worker mode), the inline hand-off and the worker loop.
#include "dispatcher_worker.h"

#include <spdlog/spdlog.h>

#include <algorithm>

namespace lps::node {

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
    if (mode_ == DispatchMode::POOL) {
      if (!w->scheduled) {
        w->scheduled = true;
        Schedule(w);
      }
    } else {
      w->cv.notify_one();
    }
  }
  if (dropped) {
    const uint64_t n = health_->OnDropped(s.transmitter_id);
    if (n <= 5 || n % 100 == 0)
      spdlog::warn("transmitter {}: solver fell behind, dropped a stale revolution ({} dropped so far)",
                   s.transmitter_id, n);
  }
  return true;
}

bool Dispatcher::SubmitRates(int id, const TimedRate* r, size_t n) {
  uint64_t not_after = 0, late = 0, overflow = 0;
  {
    std::lock_guard<std::mutex> l(m_);  // held: Remove/Stop cannot destroy the worker meanwhile
    auto it = workers_.find(id);
    if (it == workers_.end()) return false;
    Worker* w = it->second.get();
    std::lock_guard<std::mutex> rl(w->rate_m);
    const size_t cap = w->rate_ring.size();
    for (size_t i = 0; i < n; ++i) {
      if (r[i].t_ns <= w->rate_last_ns) {
        ++not_after;
        continue;
      }
      w->rate_last_ns = r[i].t_ns;
      if (r[i].t_ns < w->rate_solved_to) {
        ++late;
        continue;
      }
      if (w->rate_count == cap) {  // nothing solved for a while: the oldest goes
        w->rate_head = (w->rate_head + 1) % cap;
        --w->rate_count;
        ++overflow;
      }
      w->rate_ring[(w->rate_head + w->rate_count) % cap] = r[i];
      ++w->rate_count;
    }
  }
  if (not_after) health_->OnRates(id, 0, not_after);
  if (late || overflow) health_->OnRatesConsumed(id, 0, late, overflow);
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

void Dispatcher::Schedule(Worker* w) {
  {
    std::lock_guard<std::mutex> rl(ready_m_);
    ready_[(ready_head_ + ready_count_) % ready_.size()] = w;  // room for every transmitter (SetPipeline)
    ++ready_count_;
  }
  ready_cv_.notify_one();
}

// A pool thread: takes the next transmitter off the ready list and solves
// one of its revolutions; if it has more, it goes to the back of the list
// (transmitters take turns), else it leaves the list until its next sample.
// Lock order: ready_m_ is never held while taking a worker's lock.
void Dispatcher::PoolRun() {
  for (;;) {
    Worker* w = nullptr;
    {
      std::unique_lock<std::mutex> rl(ready_m_);
      ready_cv_.wait(rl, [this] { return pool_stop_ || ready_count_ > 0; });
      if (ready_count_ == 0) return;  // stopping, nothing left to clear
      w = ready_[ready_head_];
      ready_head_ = (ready_head_ + 1) % ready_.size();
      --ready_count_;
    }
    std::unique_ptr<Pipeline> retired;
    {
      std::lock_guard<std::mutex> l(w->m);
      if (w->stop || (w->count == 0 && !w->pending)) {
        w->scheduled = false;
        w->idle_cv.notify_all();
        continue;
      }
      retired = w->InstallPending();  // chain swap between two revolutions
      if (w->count == 0) {
        w->scheduled = false;
        w->idle_cv.notify_all();
        continue;
      }
      w->TakeNext();
    }
    retired.reset();  // outside the lock
    Process(w, w->work);
    {
      std::lock_guard<std::mutex> l(w->m);
      w->busy = false;
      if (!w->stop && (w->count > 0 || w->pending)) {
        Schedule(w);  // still scheduled: its next revolution, after the others'
      } else {
        w->scheduled = false;
      }
      w->idle_cv.notify_all();
    }
  }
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
      w->TakeNext();
    }
    retired.reset();  // outside the lock
    Process(w, w->work);
  }
}

}  // namespace lps::node
