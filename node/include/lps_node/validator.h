// Validation of Timing samples before they reach a solver: unknown
// transmitter or receiver ids, duplicated receivers, t1/t2 outside
// [t0, t0 + period), zero or absurd timestamps, hits of one sample that do not
// share the strobe, too many hits. Stateless and allocation-free on success.
#pragma once

#include <lps/config.h>
#include <lps_node/sample.h>

#include <cstdint>
#include <string>
#include <unordered_map>
#include <unordered_set>

namespace lps::node {

enum class RejectReason {
  NONE = 0,
  UNKNOWN_TRANSMITTER,
  UNKNOWN_RECEIVER,
  DUPLICATE_RECEIVER,
  TIME_OUT_OF_RANGE,  // t1 or t2 outside [t0, t0 + period)
  BAD_TIMESTAMP,      // zero, negative or absurd times; strobes that disagree
  TOO_MANY_HITS,
  kCount
};
const char* ToString(RejectReason r);

struct ValidatorLimits {
  int max_hits = 64;
  int64_t max_strobe_spread_ns = 1000;
  // Hub times outside [min_time_ns, max_time_ns] are absurd (0 = unset clock;
  // 4e18 ns is the year 2096).
  int64_t min_time_ns = 1;
  int64_t max_time_ns = 4000000000000000000LL;
};

class SampleValidator {
 public:
  SampleValidator(const Config& cfg, const ValidatorLimits& limits);
  // NONE when the sample is valid; otherwise the reason and, in *why, a
  // message naming the offending field.
  RejectReason Check(const TimingSample& s, std::string* why) const;
  bool KnowsTransmitter(int id) const { return period_ns_.count(id) != 0; }

 private:
  ValidatorLimits limits_;
  std::unordered_map<int, double> period_ns_;  // nominal rotor period per transmitter
  std::unordered_set<int> receivers_;
};

}  // namespace lps::node
