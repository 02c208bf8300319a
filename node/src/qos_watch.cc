#include <lps_node/qos_watch.h>

#include <algorithm>

namespace lps::node {

std::string QosPolicyName(uint32_t id) {
  static const char* const kNames[] = {
      "INVALID",          "USER_DATA",         "DURABILITY",        "PRESENTATION",
      "DEADLINE",         "LATENCY_BUDGET",    "OWNERSHIP",         "OWNERSHIP_STRENGTH",
      "LIVELINESS",       "TIME_BASED_FILTER", "PARTITION",         "RELIABILITY",
      "DESTINATION_ORDER", "HISTORY",          "RESOURCE_LIMITS",   "ENTITY_FACTORY",
      "WRITER_DATA_LIFECYCLE", "READER_DATA_LIFECYCLE", "TOPIC_DATA", "GROUP_DATA",
      "TRANSPORT_PRIORITY", "LIFESPAN",        "DURABILITY_SERVICE", "DATA_REPRESENTATION",
      "TYPE_CONSISTENCY_ENFORCEMENT",
      // Fast DDS extensions (fastdds/dds/core/policy/QosPolicies.hpp, 2.9)
      "DISABLE_POSITIVE_ACKS", "PARTICIPANT_RESOURCE_LIMITS", "PROPERTY_POLICY", "PUBLISH_MODE",
      "READER_RESOURCE_LIMITS", "RTPS_ENDPOINT", "RTPS_RELIABLE_READER", "RTPS_RELIABLE_WRITER",
      "TRANSPORT_CONFIG", "TYPE_CONSISTENCY", "WIRE_PROTOCOL_CONFIG", "WRITER_RESOURCE_LIMITS"};
  if (id < sizeof(kNames) / sizeof(kNames[0])) return kNames[id];
  return "POLICY_" + std::to_string(id);
}

const char* QosPolicyHint(uint32_t id, bool requested) {
  switch (id) {
    case 2:
      return requested ? "the writer's durability is below ours (VOLATILE < TRANSIENT_LOCAL < TRANSIENT < PERSISTENT)"
                       : "the reader requests a stronger durability than we offer";
    case 3:
      return "presentation (access scope, coherent/ordered access) differs";
    case 4:
      return requested ? "the writer's deadline period is longer than ours"
                       : "the reader requests a shorter deadline than we offer";
    case 5:
      return "latency budget: the writer's is longer than the reader's";
    case 6:
      return "ownership kinds differ (SHARED / EXCLUSIVE)";
    case 8:
      return requested ? "the writer's liveliness kind is weaker or its lease longer than ours"
                       : "the reader requests a stronger liveliness kind or a shorter lease than we offer";
    case 11:
      return requested ? "a BEST_EFFORT writer cannot serve a RELIABLE reader"
                       : "the reader requests RELIABLE and we offer BEST_EFFORT";
    case 12:
      return "destination order: BY_SOURCE_TIMESTAMP requested, BY_RECEPTION_TIMESTAMP offered";
    case 23:
      return requested ? "the writer offers a data representation we do not read: Fast DDS 2.9 reads XCDR1 only, "
                         "publish with XCDR1 (docs/ros2.md)"
                       : "the reader does not accept XCDR1, the only representation Fast DDS 2.9 writes";
    default:
      return "";
  }
}

namespace {
uint64_t* Slot(QosCounters* c, uint32_t id) {
  switch (id) {
    case 2: return &c->durability;
    case 3: return &c->presentation;
    case 4: return &c->deadline;
    case 6: return &c->ownership;
    case 8: return &c->liveliness;
    case 11: return &c->reliability;
    case 12: return &c->destination_order;
    case 23: return &c->data_representation;
    default: return &c->other;
  }
}
}  // namespace

std::string QosWatch::OnIncompatiblePolicy(const std::string& entity, bool requested, uint32_t policy_id,
                                           const std::string& detail) {
  std::lock_guard<std::mutex> l(m_);
  ++c_.incompatible_qos;
  ++*Slot(&c_, policy_id);
  const std::string name = QosPolicyName(policy_id);
  c_.last_incompatible_qos = (entity + ": " + name).substr(0, 255);
  const char* h = QosPolicyHint(policy_id, requested);
  return entity + ": incompatible QoS with a " + (requested ? "writer" : "reader") + " (" + name + ")" +
         (detail.empty() ? "" : ", " + detail) + (*h ? std::string(": ") + h : "");
}

std::string QosWatch::OnIncompatible(const std::string& entity, bool requested,
                                     const std::vector<std::pair<uint32_t, uint32_t>>& policies,
                                     uint32_t last_policy_id, uint64_t events) {
  std::lock_guard<std::mutex> l(m_);
  auto it = std::find_if(prev_.begin(), prev_.end(), [&](const auto& e) { return e.first == entity; });
  if (it == prev_.end()) it = prev_.insert(prev_.end(), {entity, {}});
  std::vector<uint32_t>& prev = it->second;
  std::vector<std::pair<uint32_t, uint64_t>> grown;
  for (const auto& [id, count] : policies) {
    if (id >= 256) continue;
    if (prev.size() <= id) prev.resize(id + 1, 0);
    if (count > prev[id]) grown.emplace_back(id, count - prev[id]);
    prev[id] = std::max(prev[id], count);
  }
  if (grown.empty()) grown.emplace_back(last_policy_id, 1);
  c_.incompatible_qos += std::max<uint64_t>(events, 1);
  std::string names, hints;
  for (const auto& [id, n] : grown) {
    *Slot(&c_, id) += n;
    names += (names.empty() ? "" : ", ") + QosPolicyName(id);
    const char* h = QosPolicyHint(id, requested);
    if (*h) hints += std::string(hints.empty() ? "" : "; ") + h;
  }
  c_.last_incompatible_qos = (entity + ": " + names).substr(0, 255);
  return entity + ": incompatible QoS with a " + (requested ? "writer" : "reader") + " (" + names +
         "), not matched" + (hints.empty() ? "" : ": " + hints);
}

void QosWatch::WriterMatched(const Handle& h, int64_t now_ns) {
  std::lock_guard<std::mutex> l(wm_);
  for (auto& w : writers_)
    if (w.h == h) {
      w.last_ns = now_ns;
      return;
    }
  writers_.push_back(Writer{h, now_ns, false});
}

void QosWatch::WriterUnmatched(const Handle& h) {
  std::lock_guard<std::mutex> l(wm_);
  writers_.erase(std::remove_if(writers_.begin(), writers_.end(), [&](const Writer& w) { return w.h == h; }),
                 writers_.end());
}

void QosWatch::Delivered(const Handle& h, int64_t now_ns) {
  std::lock_guard<std::mutex> l(wm_);
  for (auto& w : writers_)
    if (w.h == h) {
      w.last_ns = now_ns;
      w.silent = false;
      return;
    }
}

int QosWatch::CheckSilent(int64_t now_ns, int64_t limit_ns, std::vector<Handle>* newly) {
  if (limit_ns <= 0) return 0;
  int silent = 0, reports = 0;
  {
    std::lock_guard<std::mutex> l(wm_);
    for (auto& w : writers_) {
      if (now_ns - w.last_ns <= limit_ns) continue;
      ++silent;
      if (!w.silent) {
        w.silent = true;
        ++reports;
        if (newly) newly->push_back(w.h);
      }
    }
  }
  std::lock_guard<std::mutex> l(m_);
  c_.silent_timing_writers = silent;
  c_.silent_timing_writer_reports += static_cast<uint64_t>(reports);
  return silent;
}

QosCounters QosWatch::Snapshot() const {
  std::lock_guard<std::mutex> l(m_);
  QosCounters c = c_;
  c.rejected_encoding = rejected_encoding_.load(std::memory_order_relaxed);
  return c;
}

std::string HandleHex(const QosWatch::Handle& h) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (uint8_t b : h) {
    s += d[b >> 4];
    s += d[b & 15];
  }
  return s;
}

}  // namespace lps::node
