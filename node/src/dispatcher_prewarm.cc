// Dispatcher: pre-warming (the twin pipelines, dispatcher.h).
#include "dispatcher_worker.h"

#include <pthread.h>
#include <sched.h>

#include <algorithm>

namespace lps::node {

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
