#include <lps_node/hub_clock.h>

#include <algorithm>

namespace lps::node {

void HubClockMap::Observe(int64_t last_hit_hub_ns, int64_t taken_host_ns) {
  const int64_t d = taken_host_ns - last_hit_hub_ns;
  if (have_ && (d < offset_ - kJumpNs || d > offset_ + kJumpNs)) {
    blocks_ = next_block_ = 0;
    cur_n_ = 0;
    have_ = false;
    ++resets_;
  }
  cur_min_ = cur_n_ == 0 ? d : std::min(cur_min_, d);
  if (++cur_n_ == kBlock) {
    block_min_[static_cast<size_t>(next_block_)] = cur_min_;
    next_block_ = (next_block_ + 1) % kBlocks;
    blocks_ = std::min(blocks_ + 1, kBlocks);
    cur_n_ = 0;
  }
  Recompute();
  have_ = true;
}

void HubClockMap::Recompute() {
  // The window: the completed blocks and the current partial one. Right after
  // a block completes the partial one is empty; the window is then the last
  // kBlocks blocks.
  bool any = cur_n_ > 0;
  int64_t m = cur_min_;
  for (int i = 0; i < blocks_; ++i) {
    const int64_t b = block_min_[static_cast<size_t>(i)];
    m = any ? std::min(m, b) : b;
    any = true;
  }
  offset_ = m;
}

}  // namespace lps::node
