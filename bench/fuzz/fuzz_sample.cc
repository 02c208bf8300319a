// libFuzzer harness 3: the DDS sample path without DDS. The input is a
// sequence of Timing samples (sample_codec.h: transmitter id, sweep, hits with
// receiver ids and t0/t1/t2, arbitrary int64s). Configuration: the reference
// config/lps.yaml with its plugins (the build tree's plugin directory, found
// as the tools find it), with node.prewarm_lead_s = 0 (no warmer thread: a
// run is deterministic), node.timing_deadline_s = 0 and log_level off.
//
// For each input, fresh state (so that a saved input reproduces):
//  1. SampleValidator::Check on every sample; an accepted sample is checked
//     against an independent oracle (ids, ranges, periods, strobe spread in
//     128-bit arithmetic);
//  2. NodeCore (validator + dispatcher, inline as in config/lps.yaml +
//     pipeline + health) fed with OnTiming: every sample of the configured
//     transmitter must give exactly one published pose (solved or
//     INVALID_INPUT), every other id none but a health count, and health
//     must count every sample;
//  3. the Dispatcher alone (no validator in front: defence in depth), fed
//     the samples the validator rejected, in INLINE or, by flag bit 0,
//     WORKER mode with a wait after each sample.
// Every published pose is checked: a pose-carrying status has a finite
// pose and covariance, a failure carries a message.
#include "fuzz_util.h"
#include "sample_codec.h"

#include <lps/config.h>
#include <lps/pipeline.h>
#include <lps/plugin_host.h>
#include <lps_node/dispatcher.h>
#include <lps_node/health.h>
#include <lps_node/node_core.h>
#include <lps_node/validator.h>

#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <map>
#include <set>
#include <string>
#include <vector>

namespace {

using lps::node::TimingSample;

struct Env {
  lps::Config cfg;
  lps::PluginHost host;
  lps::node::ValidatorLimits limits;
  std::unique_ptr<lps::node::SampleValidator> validator;
  double period_ns = 0;
  std::set<int> receivers;
};

const Env& GetEnv() {
  static Env* env = [] {
    spdlog::set_level(spdlog::level::off);
    auto* e = new Env();
    e->cfg = lps::LoadConfig(lps::fuzz::ReferenceConfigPath());
    e->cfg.node["prewarm_lead_s"] = 0;
    e->cfg.node["timing_deadline_s"] = 0;
    e->cfg.node["log_level"] = "off";
    std::string err;
    e->host.LoadDirectory(lps::PluginHost::DefaultPluginDir(), &err);
    LPS_FUZZ_CHECK(!e->host.Available().empty(), "no plugins in %s", lps::PluginHost::DefaultPluginDir().c_str());
    e->validator = std::make_unique<lps::node::SampleValidator>(e->cfg, e->limits);
    LPS_FUZZ_CHECK(e->cfg.transmitters.size() == 1, "expected the reference configuration (one transmitter)");
    e->period_ns = lps::PeriodNs(e->cfg.transmitters[0].calib.omega);
    for (const auto& l : e->cfg.landmarks.all()) e->receivers.insert(l.id);
    return e;
  }();
  return *env;
}

// Independent re-statement of the validator's contract (validator.h).
void Oracle(const Env& env, const TimingSample& s) {
  LPS_FUZZ_CHECK(s.transmitter_id == env.cfg.transmitters[0].calib.id, "accepted transmitter %d", s.transmitter_id);
  LPS_FUZZ_CHECK(static_cast<int>(s.hits.size()) <= env.limits.max_hits, "accepted %zu hits", s.hits.size());
  // A receiver at most twice, and then as a hit carried across the strobe:
  // both rows share t0 and exactly one of t1, t2 (validator.cc).
  std::map<int, const lps::TimingHit*> seen;
  std::set<int> twice;
  for (const auto& h : s.hits) {
    LPS_FUZZ_CHECK(env.receivers.count(h.receiver_id), "accepted unknown receiver %d", h.receiver_id);
    auto [it, first] = seen.emplace(h.receiver_id, &h);
    if (!first) {
      const lps::TimingHit& o = *it->second;
      LPS_FUZZ_CHECK(twice.insert(h.receiver_id).second, "accepted receiver %d three times", h.receiver_id);
      LPS_FUZZ_CHECK(o.t0 == h.t0 && ((o.t1 == h.t1) != (o.t2 == h.t2)),
                     "accepted receiver %d twice, not as a hit carried across the strobe", h.receiver_id);
    }
    for (int64_t t : {h.t0, h.t1, h.t2})
      LPS_FUZZ_CHECK(t >= env.limits.min_time_ns && t <= env.limits.max_time_ns, "accepted time %lld",
                     static_cast<long long>(t));
    for (int64_t t : {h.t1, h.t2}) {
      const __int128 d = static_cast<__int128>(t) - h.t0;
      LPS_FUZZ_CHECK(d >= 0 && static_cast<long double>(d) < env.period_ns, "accepted t - t0 = %lld",
                     static_cast<long long>(d));
    }
    const __int128 spread = static_cast<__int128>(h.t0) - s.hits[0].t0;
    LPS_FUZZ_CHECK(spread <= env.limits.max_strobe_spread_ns && -spread <= env.limits.max_strobe_spread_ns,
                   "accepted strobe spread %lld", static_cast<long long>(spread));
  }
}

class CheckingSink : public lps::node::PoseSink {
 public:
  void Publish(const lps::node::PoseOut& p) override {
    ++published_;
    if (lps::HasPose(p.status)) {
      LPS_FUZZ_CHECK(p.pose.C.allFinite() && p.pose.T.allFinite(), "status %s with a non-finite pose",
                     lps::ToString(p.status));
      LPS_FUZZ_CHECK(p.covariance.allFinite(), "status %s with a non-finite covariance", lps::ToString(p.status));
      LPS_FUZZ_CHECK(p.receivers_used >= 0 && p.receivers_used <= 64, "receivers_used %d", p.receivers_used);
      LPS_FUZZ_CHECK(std::isfinite(p.residual_rms_rad) && p.residual_rms_rad >= 0, "residual %g", p.residual_rms_rad);
    } else if (p.status != lps::SolveStatus::OK) {
      LPS_FUZZ_CHECK(!p.message.empty(), "status %s without a message", lps::ToString(p.status));
    }
  }
  uint64_t published() const { return published_.load(); }

 private:
  std::atomic<uint64_t> published_{0};
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const Env& env = GetEnv();
  uint8_t flags = 0;
  std::vector<TimingSample> samples;
  lps::fuzz::DecodeSamples(data, size, &flags, &samples);

  // 1. Validator.
  std::string why;
  std::vector<bool> rejected(samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    why.clear();
    const auto r = env.validator->Check(samples[i], &why);
    rejected[i] = r != lps::node::RejectReason::NONE;
    if (!rejected[i])
      Oracle(env, samples[i]);
    else
      LPS_FUZZ_CHECK(!why.empty(), "rejected (%s) without a message", lps::node::ToString(r));
  }

  // 2. The node without DDS.
  {
    CheckingSink sink;
    lps::node::NodeCore core(&sink);
    std::string err;
    LPS_FUZZ_CHECK(core.Start(env.cfg, &err), "NodeCore::Start: %s", err.c_str());
    // flags bit 1: gyro samples too (NodeCore::OnRate, before each timing
    // sample), one per hit, made of its fuzzed values: t_ns = t1, wx = the
    // bits of t2 as a double (NaN, inf, huge, denormal), wy and wz small.
    const bool gyro = flags & 2;
    uint64_t rates = 0;
    lps::node::RateBatch b;
    for (const auto& s : samples) {
      if (gyro) {
        b.transmitter_id = s.transmitter_id;
        b.samples.clear();
        for (const auto& hit : s.hits) {
          lps::TimedRate g;
          g.t_ns = hit.t1;
          std::memcpy(&g.w[0], &hit.t2, sizeof(double));
          g.w[1] = static_cast<double>(hit.t0 % 1000) * 1e-3;
          g.w[2] = static_cast<double>(hit.receiver_id % 1000) * 1e-2;
          b.samples.push_back(g);
        }
        rates += b.samples.size();
        core.OnRate(b);
      }
      core.OnTiming(s);
    }
    LPS_FUZZ_CHECK(core.WaitIdle(std::chrono::seconds(10)), "node not idle after 10 s");
    const uint64_t n = samples.size();
    uint64_t unknown = 0;
    for (const auto& s : samples) unknown += s.transmitter_id != env.cfg.transmitters[0].calib.id;
    // Inline dispatch (config/lps.yaml): one pose (solved or INVALID_INPUT) per sample of the
    // configured transmitter, none lost; samples of other ids are only counted (no
    // pose, so that a storm of ids cannot use up the pose writer's instances).
    LPS_FUZZ_CHECK(sink.published() == n - unknown, "%llu samples (%llu of unknown ids), %llu poses published",
                   static_cast<unsigned long long>(n), static_cast<unsigned long long>(unknown),
                   static_cast<unsigned long long>(sink.published()));
    const auto h = core.health().Snapshot();
    LPS_FUZZ_CHECK(h.samples_in == n, "health samples_in %llu for %llu samples",
                   static_cast<unsigned long long>(h.samples_in), static_cast<unsigned long long>(n));
    LPS_FUZZ_CHECK(h.rejected_unknown_transmitter == unknown, "health: %llu unknown-id samples counted for %llu",
                   static_cast<unsigned long long>(h.rejected_unknown_transmitter),
                   static_cast<unsigned long long>(unknown));
    // Every gyro sample accounted for: in = rejected + used + late + unused
    // + still buffered (at most Dispatcher::kRateBuffer).
    LPS_FUZZ_CHECK(h.rate_samples_in == rates, "health rate_samples_in %llu for %llu gyro samples",
                   static_cast<unsigned long long>(h.rate_samples_in), static_cast<unsigned long long>(rates));
    for (const auto& t : h.transmitters) {
      const uint64_t out = t.rate_samples_rejected + t.rate_samples_used + t.rate_samples_late + t.rate_samples_unused;
      LPS_FUZZ_CHECK(out <= t.rate_samples_in && t.rate_samples_in - out <= lps::node::Dispatcher::kRateBuffer,
                     "transmitter %d: %llu gyro samples in, %llu accounted for", t.transmitter_id,
                     static_cast<unsigned long long>(t.rate_samples_in), static_cast<unsigned long long>(out));
    }
    core.Stop();
  }

  // 3. The dispatcher with no validator in front.
  {
    CheckingSink sink;
    lps::node::HealthRegistry health;
    const auto& tx = env.cfg.transmitters[0];
    std::string err;
    auto p = lps::Pipeline::Create(env.host, tx, env.cfg, &err);
    LPS_FUZZ_CHECK(p, "Pipeline::Create: %s", err.c_str());
    health.SetTransmitter(tx.calib.id, p->ChainString());
    const bool worker = flags & 1;
    lps::node::Dispatcher d(&sink, &health, 2, env.limits.max_hits,
                            worker ? lps::node::DispatchMode::WORKER : lps::node::DispatchMode::INLINE, 0);
    d.SetPipeline(std::move(p));
    uint64_t submitted = 0;
    for (size_t i = 0; i < samples.size(); ++i) {
      // Only what the validator rejects: accepted samples took this path in 2 already
      // (and solves are the harness's main cost).
      if (!rejected[i]) continue;
      if (d.Submit(samples[i])) ++submitted;
      if (worker) LPS_FUZZ_CHECK(d.WaitIdle(std::chrono::seconds(10)), "dispatcher not idle after 10 s");
    }
    LPS_FUZZ_CHECK(d.WaitIdle(std::chrono::seconds(10)), "dispatcher not idle after 10 s");
    LPS_FUZZ_CHECK(sink.published() == submitted, "%llu submitted, %llu published",
                   static_cast<unsigned long long>(submitted), static_cast<unsigned long long>(sink.published()));
    d.Stop();
  }
  return 0;
}
