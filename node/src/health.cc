#include <lps_node/health.h>
#include <lps_node/sample.h>

#include <algorithm>
#include <chrono>

namespace lps::node {

int64_t HostNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

HealthRegistry::HealthRegistry(std::string node_name) : start_ns_(HostNowNs()) { node_.node_name = std::move(node_name); }

HealthRegistry::Tx* HealthRegistry::FindLocked(int id) {
  auto it = tx_.find(id);
  return it == tx_.end() ? nullptr : &it->second;
}

void HealthRegistry::SetNodeName(const std::string& name) {
  std::lock_guard<std::mutex> l(m_);
  node_.node_name = name;
}

void HealthRegistry::SetTransmitter(int id, const std::string& chain) {
  std::lock_guard<std::mutex> l(m_);
  Tx& t = tx_[id];
  t.c.transmitter_id = id;
  t.c.chain = chain;
  if (t.window.empty()) t.window.assign(kWindow, 0);
}

void HealthRegistry::RemoveTransmitter(int id) {
  std::lock_guard<std::mutex> l(m_);
  tx_.erase(id);
}

uint64_t HealthRegistry::OnSample(int id, int64_t sweep, uint64_t* total, int64_t arrival_ns) {
  std::lock_guard<std::mutex> l(m_);
  ++node_.samples_in;
  Tx* t = FindLocked(id);
  if (!t) return 0;
  ++t->c.samples_in;
  if (arrival_ns >= 0) {
    t->last_arrival_ns = arrival_ns;
    t->deadline_periods_counted = 0;
  }
  uint64_t gap = 0;
  if (t->have_sweep) {
    if (sweep == t->last_sweep) {
      ++t->c.sweeps_repeated;
    } else if (sweep < t->last_sweep) {
      ++t->c.sweeps_backwards;
    } else {
      // sweep > last: the difference is in [1, 2^64 - 1], exact in uint64.
      const uint64_t step = static_cast<uint64_t>(sweep) - static_cast<uint64_t>(t->last_sweep);
      if (step - 1 > kMaxSweepGap)
        ++t->c.sweep_jumps;
      else
        gap = step - 1;
    }
  }
  t->last_sweep = sweep;
  t->have_sweep = true;
  t->c.sweeps_missed += gap;
  node_.sweeps_missed += gap;
  if (total) *total = t->c.sweeps_missed;
  return gap;
}

uint64_t HealthRegistry::OnReject(int id, RejectReason r, const std::string& why) {
  std::lock_guard<std::mutex> l(m_);
  ++node_.rejected;
  if (r == RejectReason::UNKNOWN_TRANSMITTER) {
    node_.last_unknown_transmitter = id;
    return ++node_.rejected_unknown_transmitter;
  }
  Tx* t = FindLocked(id);
  if (!t) return node_.rejected;
  ++t->c.rejected_by[static_cast<size_t>(r)];
  t->c.last_reject = why;
  return ++t->c.rejected;
}

uint64_t HealthRegistry::OnDuplicateSource(int id, bool new_source) {
  std::lock_guard<std::mutex> l(m_);
  ++node_.duplicate_source_samples;
  Tx* t = FindLocked(id);
  if (!t) return node_.duplicate_source_samples;
  if (new_source) ++t->c.duplicate_sources;
  return ++t->c.duplicate_source_samples;
}

uint64_t HealthRegistry::OnDdsSampleLost(uint64_t n) {
  std::lock_guard<std::mutex> l(m_);
  return node_.samples_lost_in_dds += n;
}

uint64_t HealthRegistry::OnDdsSampleRejected(uint64_t n) {
  std::lock_guard<std::mutex> l(m_);
  return node_.samples_rejected_in_dds += n;
}

void HealthRegistry::OnPose(int id, SolveStatus s, int64_t solve_ns, bool solved, int hits_rejected) {
  std::lock_guard<std::mutex> l(m_);
  ++node_.poses_out;
  const uint64_t rej = hits_rejected > 0 ? static_cast<uint64_t>(hits_rejected) : 0;
  node_.hits_rejected += rej;
  Tx* t = FindLocked(id);
  if (!t) return;
  ++t->c.poses_out;
  t->c.hits_rejected += rej;
  if (rej > 0) ++t->c.revolutions_with_rejected_hits;
  const auto k = static_cast<size_t>(s);
  if (k < t->c.poses_by_status.size()) ++t->c.poses_by_status[k];
  if (solved) {
    t->window[t->next] = solve_ns;
    t->next = (t->next + 1) % kWindow;
    t->filled = std::min(t->filled + 1, kWindow);
  }
}

uint64_t HealthRegistry::OnDropped(int id, uint64_t n) {
  std::lock_guard<std::mutex> l(m_);
  node_.dropped_stale += n;
  Tx* t = FindLocked(id);
  return t ? (t->c.dropped_stale += n) : node_.dropped_stale;
}

uint64_t HealthRegistry::OnRates(int id, uint64_t n, uint64_t rejected) {
  std::lock_guard<std::mutex> l(m_);
  node_.rate_samples_in += n;
  node_.rate_samples_rejected += rejected;
  Tx* t = FindLocked(id);
  if (!t) return node_.rate_samples_rejected;
  t->c.rate_samples_in += n;
  return t->c.rate_samples_rejected += rejected;
}

void HealthRegistry::OnRatesConsumed(int id, uint64_t used, uint64_t late, uint64_t unused) {
  std::lock_guard<std::mutex> l(m_);
  Tx* t = FindLocked(id);
  if (!t) return;
  t->c.rate_samples_used += used;
  t->c.rate_samples_late += late;
  t->c.rate_samples_unused += unused;
}

uint64_t HealthRegistry::OnDroppedOverRate(int id) {
  std::lock_guard<std::mutex> l(m_);
  ++node_.dropped_over_rate;
  Tx* t = FindLocked(id);
  return t ? ++t->c.dropped_over_rate : node_.dropped_over_rate;
}

uint64_t HealthRegistry::OnRequestedDeadlineMissed(int id, uint64_t n) {
  std::lock_guard<std::mutex> l(m_);
  node_.requested_deadline_missed += n;
  Tx* t = FindLocked(id);
  return t ? (t->c.requested_deadline_missed += n) : node_.requested_deadline_missed;
}

int64_t HealthRegistry::CheckTimingDeadlines(int64_t now_ns, int64_t period_ns,
                                             std::vector<std::pair<int, uint64_t>>* missed) {
  if (period_ns <= 0) return -1;
  std::lock_guard<std::mutex> l(m_);
  int64_t next = -1;
  for (auto& [id, t] : tx_) {
    if (t.last_arrival_ns < 0) continue;
    const int64_t since = now_ns - t.last_arrival_ns;
    const uint64_t periods = since > 0 ? static_cast<uint64_t>(since / period_ns) : 0;
    if (periods > t.deadline_periods_counted) {
      const uint64_t n = periods - t.deadline_periods_counted;
      t.deadline_periods_counted = periods;
      t.c.requested_deadline_missed += n;
      node_.requested_deadline_missed += n;
      if (missed) missed->emplace_back(id, t.c.requested_deadline_missed);
    }
    const int64_t due = t.last_arrival_ns + static_cast<int64_t>(t.deadline_periods_counted + 1) * period_ns;
    if (next < 0 || due < next) next = due;
  }
  return next;
}

uint64_t HealthRegistry::OnOfferedDeadlineMissed(int id, uint64_t n) {
  std::lock_guard<std::mutex> l(m_);
  node_.offered_deadline_missed += n;
  Tx* t = FindLocked(id);
  return t ? (t->c.offered_deadline_missed += n) : node_.offered_deadline_missed;
}

void HealthRegistry::OnLivelinessLost(uint64_t n) {
  std::lock_guard<std::mutex> l(m_);
  node_.liveliness_lost += n;
}

void HealthRegistry::OnLivelinessChanged(int alive_count, uint64_t changes) {
  std::lock_guard<std::mutex> l(m_);
  node_.alive_timing_writers = alive_count;
  node_.liveliness_changes += changes;
}

void HealthRegistry::OnReload(bool ok, const std::string& what) {
  std::lock_guard<std::mutex> l(m_);
  ++(ok ? node_.reloads_ok : node_.reloads_failed);
  node_.last_reload = what;
}

bool HealthRegistry::OnSurveyFlag(const SurveyFlagSnapshot& f) {
  std::lock_guard<std::mutex> l(m_);
  Tx* t = FindLocked(f.transmitter_id);
  if (!t) return false;
  for (auto& x : t->c.flagged_receivers)
    if (x.receiver_id == f.receiver_id) {
      if (x.measured == f.measured) return false;
      const int64_t sweep = x.sweep;
      x = f;
      x.sweep = sweep;  // when it was flagged
      return true;
    }
  ++node_.survey_flags;
  ++t->c.survey_flags;
  t->c.flagged_receivers.push_back(f);
  return true;
}

size_t HealthRegistry::ClearSurveyFlags(int id) {
  std::lock_guard<std::mutex> l(m_);
  Tx* t = FindLocked(id);
  if (!t) return 0;
  const size_t n = t->c.flagged_receivers.size();
  t->c.flagged_receivers.clear();
  return n;
}

HealthSnapshot HealthRegistry::Snapshot() const {
  // Copy under m_, sort outside it: with the inline dispatch every solve
  // records into this registry on the DDS receive thread, and sorting kWindow
  // solve times per transmitter under m_ blocked those threads for 0.6-1 ms
  // once per health period at 100 transmitters; with only the copies under m_,
  // a concurrent OnPose waited at most ~0.15-0.3 ms (measured, 100 x 1024).
  std::lock_guard<std::mutex> sl(snap_m_);
  HealthSnapshot s;
  std::vector<size_t> filled;
  {
    std::lock_guard<std::mutex> l(m_);
    s = node_;
    s.transmitters.reserve(tx_.size());
    filled.reserve(tx_.size());
    snap_windows_.resize(tx_.size() * kWindow);
    size_t i = 0;
    for (const auto& [id, t] : tx_) {
      s.transmitters.push_back(t.c);
      filled.push_back(t.filled);
      std::copy(t.window.begin(), t.window.begin() + static_cast<long>(t.filled),
                snap_windows_.begin() + static_cast<long>(i * kWindow));
      ++i;
    }
  }
  s.uptime_ns = HostNowNs() - start_ns_;
  for (size_t i = 0; i < filled.size(); ++i) {
    if (filled[i] == 0) continue;
    const auto w = snap_windows_.begin() + static_cast<long>(i * kWindow);
    const size_t n = filled[i];
    std::sort(w, w + static_cast<long>(n));
    auto pct = [&](double p) {
      return w[static_cast<long>(std::min(n - 1, static_cast<size_t>(p * static_cast<double>(n - 1) + 0.5)))];
    };
    TransmitterHealthSnapshot& c = s.transmitters[i];
    c.solve_ns_p50 = pct(0.5);
    c.solve_ns_p90 = pct(0.9);
    c.solve_ns_p99 = pct(0.99);
    c.solve_ns_max = w[static_cast<long>(n - 1)];
  }
  return s;
}

}  // namespace lps::node
