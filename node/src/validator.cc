#include <lps_node/validator.h>

#include <cstdio>

namespace lps::node {

const char* ToString(RejectReason r) {
  switch (r) {
    case RejectReason::NONE: return "NONE";
    case RejectReason::UNKNOWN_TRANSMITTER: return "UNKNOWN_TRANSMITTER";
    case RejectReason::UNKNOWN_RECEIVER: return "UNKNOWN_RECEIVER";
    case RejectReason::DUPLICATE_RECEIVER: return "DUPLICATE_RECEIVER";
    case RejectReason::TIME_OUT_OF_RANGE: return "TIME_OUT_OF_RANGE";
    case RejectReason::BAD_TIMESTAMP: return "BAD_TIMESTAMP";
    case RejectReason::TOO_MANY_HITS: return "TOO_MANY_HITS";
    case RejectReason::kCount: break;
  }
  return "?";
}

SampleValidator::SampleValidator(const Config& cfg, const ValidatorLimits& limits) : limits_(limits) {
  for (const auto& t : cfg.transmitters) period_ns_[t.calib.id] = PeriodNs(t.calib.omega);
  for (const auto& l : cfg.landmarks.all()) receivers_.insert(l.id);
  // survey: unknown (a new receiver, not yet located): its hits are accepted
  // and left out of the solve (Dispatcher).
  for (int id : cfg.unsurveyed) receivers_.insert(id);
}

namespace {
RejectReason Reject(RejectReason r, std::string* why, const char* fmt, long long a = 0, long long b = 0,
                    long long c = 0) {
  if (why) {
    char buf[256];
    std::snprintf(buf, sizeof buf, fmt, a, b, c);
    *why = std::string(ToString(r)) + ": " + buf;
  }
  return r;
}
}  // namespace

RejectReason SampleValidator::Check(const TimingSample& s, std::string* why) const {
  auto it = period_ns_.find(s.transmitter_id);
  if (it == period_ns_.end())
    return Reject(RejectReason::UNKNOWN_TRANSMITTER, why, "transmitter %lld is not configured", s.transmitter_id);
  const double period = it->second;
  const long long n = static_cast<long long>(s.hits.size());
  if (n > limits_.max_hits)
    return Reject(RejectReason::TOO_MANY_HITS, why, "%lld hits, at most %lld allowed", n, limits_.max_hits);
  for (long long i = 0; i < n; ++i) {
    const TimingHit& h = s.hits[i];
    const int64_t ts[3] = {h.t0, h.t1, h.t2};
    static const char* names[3] = {"t0", "t1", "t2"};
    for (int k = 0; k < 3; ++k) {
      if (ts[k] < limits_.min_time_ns || ts[k] > limits_.max_time_ns) {
        char f[160];
        std::snprintf(f, sizeof f, "receiver %%lld: %s = %%lld ns is zero or absurd (valid %%lld..4e18)", names[k]);
        return Reject(RejectReason::BAD_TIMESTAMP, why, f, h.receiver_id, ts[k], limits_.min_time_ns);
      }
    }
  }
  for (long long i = 0; i < n; ++i) {
    const TimingHit& h = s.hits[i];
    if (!receivers_.count(h.receiver_id))
      return Reject(RejectReason::UNKNOWN_RECEIVER, why, "receiver %lld is not in the landmark map", h.receiver_id);
    // A receiver may appear twice when motion carried one plane's hit across
    // the strobe (docs/tracking.md): the two rows share the strobe and one
    // plane time and differ in the other. The tracker uses every hit at its own
    // instant; anything else (identical rows, both times different, a third
    // row) is a duplicate.
    int seen = 0;
    for (long long j = 0; j < i; ++j) {
      const TimingHit& o = s.hits[j];
      if (o.receiver_id != h.receiver_id) continue;
      const bool crossing = o.t0 == h.t0 && ((o.t1 == h.t1) != (o.t2 == h.t2));
      if (!crossing || ++seen > 1)
        return Reject(RejectReason::DUPLICATE_RECEIVER, why, "receiver %lld appears at hits %lld and %lld",
                      h.receiver_id, j, i);
    }
  }
  for (long long i = 0; i < n; ++i) {
    const TimingHit& h = s.hits[i];
    const int64_t d1 = h.t1 - h.t0, d2 = h.t2 - h.t0;
    if (d1 < 0 || static_cast<double>(d1) >= period)
      return Reject(RejectReason::TIME_OUT_OF_RANGE, why, "receiver %lld: t1 - t0 = %lld ns outside [0, %lld) ns",
                    h.receiver_id, d1, static_cast<long long>(period));
    if (d2 < 0 || static_cast<double>(d2) >= period)
      return Reject(RejectReason::TIME_OUT_OF_RANGE, why, "receiver %lld: t2 - t0 = %lld ns outside [0, %lld) ns",
                    h.receiver_id, d2, static_cast<long long>(period));
    const int64_t spread = h.t0 - s.hits[0].t0;
    if (spread > limits_.max_strobe_spread_ns || -spread > limits_.max_strobe_spread_ns)
      return Reject(RejectReason::BAD_TIMESTAMP, why,
                    "receiver %lld: strobe t0 differs from the first hit's by %lld ns (max %lld)", h.receiver_id,
                    spread, limits_.max_strobe_spread_ns);
  }
  return RejectReason::NONE;
}

}  // namespace lps::node
