// QoS interoperability bookkeeping of the node, without DDS types:
// the names of the DDS QoS policies, the incompatible-QoS events of every
// reader and writer (counted per policy, for health and the log), timing
// samples in an encoding the node cannot read, and matched timing writers
// that deliver nothing. The DDS glue (dds_qos.h) feeds it from the listeners.
// Thread-safe.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace lps::node {

// The DDS name of a QoS policy id (DDS 1.4 and XTypes ids 1-24, as in
// RequestedIncompatibleQosStatus::last_policy_id; Fast DDS's own extensions
// 25-36 by their Fast DDS names), e.g. 8 -> "LIVELINESS"; "POLICY_<id>" else.
std::string QosPolicyName(uint32_t id);
// What to check for a policy a peer is incompatible with. requested: our
// reader refused a writer (else our writer refused a reader). "" if nothing
// specific.
const char* QosPolicyHint(uint32_t id, bool requested);

struct QosCounters {
  uint64_t incompatible_qos = 0;  // events
  uint64_t durability = 0, deadline = 0, liveliness = 0, reliability = 0, ownership = 0, destination_order = 0,
           presentation = 0, data_representation = 0, other = 0;  // per policy
  std::string last_incompatible_qos;
  uint64_t rejected_encoding = 0;
  int silent_timing_writers = 0;
  uint64_t silent_timing_writer_reports = 0;
};

class QosWatch {
 public:
  // A writer or reader's GUID (DDS instance handle), 16 bytes.
  using Handle = std::array<uint8_t, 16>;

  // One incompatible-QoS callback of `entity` ("lps/timing reader"):
  // `policies` are the status's cumulative counts per policy id, `events`
  // the total_count_change. Every policy whose count grew since this
  // entity's previous callback is counted once per growth (the last_policy_id
  // when none grew). Returns the log line: the entity, every policy by name,
  // and what to check.
  std::string OnIncompatible(const std::string& entity, bool requested,
                             const std::vector<std::pair<uint32_t, uint32_t>>& policies, uint32_t last_policy_id,
                             uint64_t events);
  // One incompatibility found by the node itself (not by a DDS status):
  // counted under `policy_id`; returns the log line (as OnIncompatible's,
  // `detail` appended).
  std::string OnIncompatiblePolicy(const std::string& entity, bool requested, uint32_t policy_id,
                                   const std::string& detail);
  // A timing sample whose encapsulation the node cannot decode (dropped);
  // returns the count so far. Lock-free.
  uint64_t OnRejectedEncoding() { return rejected_encoding_.fetch_add(1, std::memory_order_relaxed) + 1; }

  // Matched timing writers that deliver nothing. WriterMatched on a match
  // (now: steady ns), WriterUnmatched when it goes, Delivered for every
  // sample the node takes from it (the hot path: one uncontended mutex, a
  // linear search over the matched writers, no allocation).
  void WriterMatched(const Handle& h, int64_t now_ns);
  void WriterUnmatched(const Handle& h);
  void Delivered(const Handle& h, int64_t now_ns);
  // Writers matched for more than limit_ns that delivered nothing in the
  // last limit_ns. Appends the ones that became silent since the previous
  // call to *newly (each reported once until it delivers again); returns how
  // many are silent now. limit_ns <= 0: off (returns 0).
  int CheckSilent(int64_t now_ns, int64_t limit_ns, std::vector<Handle>* newly);

  QosCounters Snapshot() const;

 private:
  struct Writer {
    Handle h{};
    int64_t last_ns = 0;  // match time, then last delivery
    bool silent = false;
  };
  mutable std::mutex m_;
  QosCounters c_;
  std::vector<std::pair<std::string, std::vector<uint32_t>>> prev_;  // per entity: counts by policy id
  std::mutex wm_;
  std::vector<Writer> writers_;
  std::atomic<uint64_t> rejected_encoding_{0};
};

std::string HandleHex(const QosWatch::Handle& h);

// Whether a serialized payload (4-byte encapsulation header first) is plain
// XCDR1, CDR_BE {0, 0} or CDR_LE {0, 1}: the only encodings Fast CDR 1.0
// (Fast DDS 2.9) decodes. XCDR2 (PLAIN_CDR2 0x0006/7, DELIMITED 0x0008/9,
// PL_CDR2 0x000a/b) and parameter lists are not. Payloads shorter than the
// header are left to deserialisation (true).
inline bool IsPlainCdr(const uint8_t* data, uint32_t length) {
  return !data || length < 4 || (data[0] == 0 && data[1] <= 1);
}

}  // namespace lps::node
