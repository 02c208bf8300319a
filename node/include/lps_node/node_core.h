// The node without DDS: configuration (load, validate, reload),
// plugins, validation of every Timing sample, dispatch to the transmitters'
// pipelines, health. The DDS glue (dds_node.h) feeds OnTiming() from its
// listener and publishes what the PoseSink receives.
#pragma once

#include <lps/config.h>
#include <lps/plugin_host.h>
#include <lps_node/dispatcher.h>
#include <lps_node/health.h>
#include <lps_node/node_options.h>
#include <lps_node/validator.h>

#include <atomic>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace lps::node {

class NodeCore {
 public:
  explicit NodeCore(PoseSink* sink);
  ~NodeCore();

  // Loads the configuration, the plugins and every transmitter's pipeline.
  // False with *error (file:line: field: what) on any failure.
  bool Start(const std::string& config_path, std::string* error);
  bool Start(const Config& cfg, std::string* error);

  // Re-reads the configuration and validates all of it (parses, builds every
  // new pipeline) before applying anything; on error the running chains stay
  // and *error says why. Changes to the `node:` section other than
  // log_level need a restart (logged). A transmitter whose pipeline inputs
  // are unchanged (TransmitterConfig::fingerprint) keeps its running
  // pipeline and its track. Counted in health.
  bool Reload(const std::string& config_path, std::string* error);
  bool Reload(const Config& cfg, std::string* error);

  // DDS listener thread: validate, count, reject (INVALID_INPUT pose) or queue.
  // Also restarts the transmitter's timing deadline (node.timing_deadline_s),
  // which a thread of this class checks without a wake-up per sample.
  void OnTiming(const TimingSample& s);
  // A sample of an unconfigured transmitter: counted in health
  // (rejected_unknown_transmitter, last_unknown_transmitter) and logged at
  // most once a second; no pose. Any thread; allocation-free.
  void OnUnknownTransmitter(int id, int64_t sweep);
  // Gyro samples (topic <prefix>rate; the rate listener thread, or any
  // thread): each is checked (lps::CheckRateSample) and the valid ones go to
  // the transmitter's buffer (Dispatcher::SubmitRates), where the revolution
  // they fall in picks them up; invalid ones, and all of an unconfigured
  // transmitter, are counted in health and logged (rate-limited). No
  // allocation.
  void OnRate(const RateBatch& b);

  void Stop();
  bool WaitIdle(std::chrono::milliseconds t) const { return !dispatcher_ || dispatcher_->WaitIdle(t); }

  HealthRegistry& health() { return health_; }
  // A copy: Reload (the signal thread) updates the options while the DDS
  // threads run.
  NodeOptions options() const;
  // node.health_period_s as now configured (read by the health thread while
  // a reload may write it).
  double health_period_s() const { return health_period_s_.load(std::memory_order_relaxed); }
  // Whether `id` is a configured transmitter (any thread).
  bool KnowsTransmitter(int id) const;
  // Plugins load only from PluginHost::DefaultPluginDir() (the build or
  // install plugin directory); a configuration's plugin_dir elsewhere is
  // refused unless allowed here (lps_node --allow-plugin-dir). Before Start.
  void AllowConfiguredPluginDir(bool allow) { allow_plugin_dir_ = allow; }
  std::string ChainOf(int id) const { return dispatcher_ ? dispatcher_->ChainOf(id) : std::string(); }
  std::vector<std::string> AvailablePlugins() const;

 private:
  // cfg with node.shard applied (ApplyShard): `shard` is the running
  // shard on a reload (a changed one needs a restart), null at start.
  bool Sharded(const Config& cfg, const ShardOptions* shard, Config* out, std::string* error);
  bool Build(const Config& cfg, std::vector<std::unique_ptr<Pipeline>>* pipelines, NodeOptions* opts,
             std::shared_ptr<PluginHost>* host, std::string* error);
  void Apply(const Config& cfg, std::vector<std::unique_ptr<Pipeline>> pipelines, const NodeOptions& opts);
  std::shared_ptr<const SampleValidator> validator() const;
  void DeadlineLoop();

  PoseSink* sink_;
  HealthRegistry health_;
  std::unique_ptr<Dispatcher> dispatcher_;  // created by Start (queue depth from the options)
  mutable std::mutex opt_m_;  // guards options_ (written by Start/Reload)
  NodeOptions options_;
  std::atomic<double> health_period_s_{1.0};
  bool allow_plugin_dir_ = false;
  LogRateLimit unknown_log_{1'000'000'000, 5};
  LogRateLimit rate_log_{1'000'000'000, 5};
  std::vector<std::shared_ptr<PluginHost>> hosts_;  // kept alive: solvers' code lives there
  std::map<int, std::string> fingerprints_;  // TransmitterConfig::fingerprint of each running pipeline (Apply)
  mutable std::mutex vm_;
  std::shared_ptr<const SampleValidator> validator_;
  bool started_ = false;
  PoseOut reject_;  // rejection pose, listener thread only

  // Timing deadline checker (HealthRegistry::CheckTimingDeadlines).
  std::atomic<int64_t> deadline_ns_{0};  // 0 = off
  std::mutex dl_m_;
  std::condition_variable dl_cv_;
  bool dl_stop_ = false;
  std::thread dl_thread_;
};

// spdlog level from a name (trace, debug, info, warn, error); false if unknown.
bool SetLogLevel(const std::string& name);

}  // namespace lps::node
