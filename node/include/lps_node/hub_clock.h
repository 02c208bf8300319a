// Hub clock -> host clock, for the stamps of the ROS 2 output
// (docs/ros2.md). The hub's times (t0, t1, t2) are on a clock of its own; a
// ROS 2 header wants the strobe instant on the host clock (CLOCK_REALTIME).
//
// A revolution's sample cannot be taken before its last hit happened, so for
// every revolution  taken_host - last_hit_hub >= offset  (offset = host time
// minus hub time, assumed constant over a few seconds). The estimate is the
// minimum of (taken_host - last_hit_hub) over a sliding window of
// kBlocks x kBlock revolutions (about 4 s at 30 rev/s): it converges to the
// offset plus the smallest delay between a last hit and the node taking the
// sample, and never maps a strobe before its true host instant. A change of
// more than kJumpNs (a hub restart, a host clock step) starts it afresh.
// DDS-free, allocation-free, not thread-safe (one per transmitter, used
// under its lock).
#pragma once

#include <array>
#include <cstdint>

namespace lps::node {

class HubClockMap {
 public:
  static constexpr int kBlock = 16;
  static constexpr int kBlocks = 8;
  static constexpr int64_t kJumpNs = 1'000'000'000;

  // One revolution: its latest hit time (hub ns) and the host time at which
  // the node took its sample (ns).
  void Observe(int64_t last_hit_hub_ns, int64_t taken_host_ns);
  bool have() const { return have_; }
  // Host time of hub instant t (ns); t itself before the first Observe.
  int64_t ToHost(int64_t hub_ns) const { return hub_ns + (have_ ? offset_ : 0); }
  int64_t offset_ns() const { return offset_; }
  int resets() const { return resets_; }

 private:
  void Recompute();
  std::array<int64_t, kBlocks> block_min_{};
  int blocks_ = 0, next_block_ = 0;  // completed blocks in the ring
  int64_t cur_min_ = 0;
  int cur_n_ = 0;
  int64_t offset_ = 0;
  bool have_ = false;
  int resets_ = 0;
};

}  // namespace lps::node
