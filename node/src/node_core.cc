#include <lps_node/node_core.h>

#include <spdlog/spdlog.h>

#include <chrono>
#include <filesystem>
#include <set>

namespace lps::node {

namespace {
int64_t DeadlineNs(const NodeOptions& o) { return static_cast<int64_t>(o.timing_deadline_s * 1e9 + 0.5); }
}  // namespace

bool SetLogLevel(const std::string& name) {
  const auto lvl = spdlog::level::from_str(name);
  if (lvl == spdlog::level::off && name != "off") return false;
  spdlog::set_level(lvl);
  return true;
}

NodeCore::NodeCore(PoseSink* sink) : sink_(sink) { reject_.message.reserve(256); }

NodeCore::~NodeCore() { Stop(); }

std::vector<std::string> NodeCore::AvailablePlugins() const {
  return hosts_.empty() ? std::vector<std::string>() : hosts_.back()->Available();
}

bool NodeCore::Build(const Config& cfg, std::vector<std::unique_ptr<Pipeline>>* pipelines, NodeOptions* opts,
                     std::shared_ptr<PluginHost>* host, std::string* error) {
  const std::string where = cfg.path.empty() ? std::string("<config>") : cfg.path;
  try {
    *opts = ParseNodeOptions(cfg);
  } catch (const std::exception& e) {  // ConfigError, and anything a malformed node: section could raise
    *error = e.what();
    return false;
  }
  if (cfg.transmitters.size() > static_cast<size_t>(kMaxTransmitters)) {
    *error = where + ": transmitters: " + std::to_string(cfg.transmitters.size()) + " configured, at most " +
             std::to_string(kMaxTransmitters) + " per node (the QoS instance limit)";
    return false;
  }
  auto h = std::make_shared<PluginHost>();
  const std::string dflt = PluginHost::DefaultPluginDir();
  std::string dir = dflt;
  if (!cfg.plugin_dir.empty()) {
    // Loading a library is running its code: only the build or install
    // plugin directory, unless the operator allows the configured one.
    namespace fs = std::filesystem;
    std::error_code ec1, ec2;
    const fs::path a = fs::weakly_canonical(cfg.plugin_dir, ec1), b = fs::weakly_canonical(dflt, ec2);
    if (!ec1 && !ec2 && a == b) {
      dir = dflt;
    } else if (allow_plugin_dir_) {
      dir = cfg.plugin_dir;
    } else {
      *error = where + ": plugin_dir: " + cfg.plugin_dir + " is not the plugin directory " + dflt +
               "; plugins load only from there unless lps_node runs with --allow-plugin-dir";
      return false;
    }
  }
  std::string e;
  if (!h->LoadDirectory(dir, &e)) {
    if (h->Available().empty()) {
      *error = "plugins: " + e;
      return false;
    }
    spdlog::warn("plugins: {}", e);
  }
  for (const auto& t : cfg.transmitters) {
    std::unique_ptr<Pipeline> p;
    try {
      p = Pipeline::Create(*h, t, cfg, &e);
    } catch (const std::exception& x) {  // set-up code: nothing may escape a reload
      e = std::string("cannot build the pipeline: ") + x.what();
    }
    if (!p) {
      *error = (cfg.path.empty() ? std::string() : cfg.path + ":" + std::to_string(t.line) + ": ") + e;
      return false;
    }
    pipelines->push_back(std::move(p));
  }
  for (const auto& l : h->LoadedPaths()) spdlog::info("plugin loaded: {}", l);
  *host = std::move(h);
  return true;
}

NodeOptions NodeCore::options() const {
  std::lock_guard<std::mutex> l(opt_m_);
  return options_;
}

bool NodeCore::KnowsTransmitter(int id) const {
  const auto v = validator();
  return v && v->KnowsTransmitter(id);
}

void NodeCore::Apply(const Config& cfg, std::vector<std::unique_ptr<Pipeline>> pipelines, const NodeOptions& opts) {
  ValidatorLimits lim;
  lim.max_hits = opts.max_hits;
  lim.max_strobe_spread_ns = opts.max_strobe_spread_ns;
  auto v = std::make_shared<const SampleValidator>(cfg, lim);
  std::set<int> ids;
  for (auto& p : pipelines) {
    const int id = p->calib().id;
    ids.insert(id);
    const std::string chain = p->ChainString();
    const std::string old = dispatcher_->ChainOf(id);
    const TransmitterConfig* tc = cfg.FindTransmitter(id);
    const std::string fp = tc ? tc->fingerprint : std::string();
    if (!old.empty() && !fp.empty() && fingerprints_[id] == fp) {
      // Nothing its pipeline is built from changed: keep it, and its track.
      spdlog::info("transmitter {}: chain {} unchanged; tracking continues", id, chain);
      continue;
    }
    fingerprints_[id] = fp;
    health_.SetTransmitter(id, chain);
    // A rebuilt pipeline monitors the survey afresh (the refreshed one).
    if (const size_t n = health_.ClearSurveyFlags(id))
      spdlog::info("transmitter {}: survey refreshed: {} flagged receiver(s) cleared, monitoring starts again", id, n);
    if (const SurveyMonitor* mon = p->survey_monitor())
      spdlog::info("transmitter {}: survey monitoring on ({} s window, false alarm {:g} per receiver and test, action {})",
                   id, mon->options().window_s, mon->options().false_alarm,
                   mon->options().action == MonitoringOptions::Action::kExclude ? "exclude" : "report");
    if (old.empty())
      spdlog::info("transmitter {}: chain {} ({:.2f} rev/s)", id, chain, p->calib().omega / kTwoPi);
    else if (old != chain)
      spdlog::info("transmitter {}: chain {} -> {} from the next revolution", id, old, chain);
    else
      spdlog::info("transmitter {}: chain {} (calibration reloaded)", id, chain);
    std::unique_ptr<Pipeline> twin;  // node.prewarm_lead_s: the same chain again, for the warmer
    if (dispatcher_->prewarming() && !hosts_.empty())
      for (const auto& t : cfg.transmitters)
        if (t.calib.id == id) {
          std::string e;
          twin = Pipeline::Create(*hosts_.back(), t, cfg, &e);
          if (!twin) spdlog::warn("transmitter {}: not pre-warmed: {}", id, e);
          break;
        }
    dispatcher_->SetPipeline(std::move(p), std::move(twin));
  }
  {
    std::lock_guard<std::mutex> l(vm_);
    validator_ = v;  // new ids valid from now on; removed ones rejected
  }
  for (int id : std::vector<int>([&] {
         std::vector<int> gone;
         for (const auto& t : health_.Snapshot().transmitters)
           if (!ids.count(t.transmitter_id)) gone.push_back(t.transmitter_id);
         return gone;
       }())) {
    spdlog::info("transmitter {}: removed from the configuration", id);
    dispatcher_->Remove(id);
    fingerprints_.erase(id);
    health_.RemoveTransmitter(id);
  }
}

bool NodeCore::Start(const std::string& path, std::string* error) {
  try {
    return Start(LoadConfig(path), error);
  } catch (const std::exception& e) {
    *error = e.what();
    return false;
  }
}

bool NodeCore::Sharded(const Config& in, const ShardOptions* running, Config* out, std::string* error) {
  *out = in;
  try {
    NodeOptions o = ParseNodeOptions(in);
    if (running) {
      if (o.shard.Describe() != running->Describe())
        spdlog::warn("reload: a change to node.shard ({} -> {}) needs a restart; keeping the running shard",
                     running->Describe(), o.shard.Describe());
      o.shard = *running;
    }
    ApplyShard(&o, out);
  } catch (const std::exception& e) {
    *error = e.what();
    return false;
  }
  return true;
}

bool NodeCore::Start(const Config& cfg_in, std::string* error) {
  Config cfg;
  if (!Sharded(cfg_in, nullptr, &cfg, error)) return false;
  std::vector<std::unique_ptr<Pipeline>> pipelines;
  NodeOptions opts;
  std::shared_ptr<PluginHost> host;
  if (!Build(cfg, &pipelines, &opts, &host, error)) return false;
  {
    std::lock_guard<std::mutex> l(opt_m_);
    options_ = opts;
  }
  health_period_s_ = opts.health_period_s;
  SetLogLevel(opts.log_level);
  spdlog::info("plugins in {}: {}", host->directory(), host->AvailableList());
  for (const auto& e : host->errors()) spdlog::warn("plugin not loaded: {}", e);
  hosts_.push_back(host);
  const DispatchMode mode = opts.dispatch;
  dispatcher_ = std::make_unique<Dispatcher>(sink_, &health_, opts.queue_depth, opts.max_hits, mode,
                                             opts.prewarm_lead_s, opts.max_rate_factor, opts.pool_threads);
  if (opts.prewarm_lead_s > 0)
    spdlog::info("pre-warming: each transmitter's chain runs on its previous revolution {} ms before the next "
                 "(node.prewarm_lead_s)", opts.prewarm_lead_s * 1e3);
  spdlog::info("dispatch: {} ({})", DispatchModeName(mode),
               mode == DispatchMode::INLINE ? std::string("solving on the DDS receive thread")
               : mode == DispatchMode::POOL
                   ? std::to_string(dispatcher_->pool_threads()) + " solver threads shared by all transmitters, queue depth " +
                         std::to_string(opts.queue_depth)
                   : "one solver thread per transmitter, queue depth " + std::to_string(opts.queue_depth));
  health_.SetNodeName(opts.name);
  Apply(cfg, std::move(pipelines), opts);
  deadline_ns_ = DeadlineNs(opts);
  if (opts.timing_deadline_s > 0)
    spdlog::info("timing deadline: {} ms per transmitter (node.timing_deadline_s)", opts.timing_deadline_s * 1e3);
  dl_stop_ = false;
  dl_thread_ = std::thread([this] { DeadlineLoop(); });
  started_ = true;
  return true;
}

void NodeCore::DeadlineLoop() {
  std::vector<std::pair<int, uint64_t>> missed;
  missed.reserve(256);
  std::unique_lock<std::mutex> l(dl_m_);
  while (!dl_stop_) {
    const int64_t period = deadline_ns_.load();
    int64_t next = -1;
    if (period > 0) {
      missed.clear();
      next = health_.CheckTimingDeadlines(SteadyNowNs(), period, &missed);
      for (const auto& [id, n] : missed)
        if (n <= 3 || n % 100 == 0)
          spdlog::warn("timing deadline missed: transmitter {} sent no revolution in time ({} misses for it)", id, n);
    }
    // Samples restart deadlines without waking this thread: it wakes at the
    // earliest deadline that could have passed, and re-checks.
    const int64_t wait_ns = next < 0 ? (period > 0 ? period : 100'000'000) : std::max<int64_t>(next - SteadyNowNs(), 0);
    dl_cv_.wait_for(l, std::chrono::nanoseconds(wait_ns + 1'000'000), [this] { return dl_stop_; });
  }
}

bool NodeCore::Reload(const std::string& path, std::string* error) {
  try {
    return Reload(LoadConfig(path), error);
  } catch (const std::exception& e) {
    *error = e.what();
    health_.OnReload(false, *error);
    spdlog::error("reload rejected, keeping the running chains: {}", *error);
    return false;
  }
}

bool NodeCore::Reload(const Config& cfg_in, std::string* error) {
  if (!started_) return Start(cfg_in, error);
  std::vector<std::unique_ptr<Pipeline>> pipelines;
  NodeOptions opts;
  std::shared_ptr<PluginHost> host;
  Config cfg;
  const ShardOptions running = options().shard;
  if (!Sharded(cfg_in, &running, &cfg, error) || !Build(cfg, &pipelines, &opts, &host, error)) {
    health_.OnReload(false, *error);
    spdlog::error("reload rejected, keeping the running chains: {}", *error);
    return false;
  }
  if (opts.domain_id != options_.domain_id || opts.topic_prefix != options_.topic_prefix ||
      opts.qos_file != options_.qos_file || opts.queue_depth != options_.queue_depth ||
      opts.max_hits != options_.max_hits || opts.name != options_.name || opts.dispatch != options_.dispatch ||
      opts.prewarm_lead_s != options_.prewarm_lead_s || opts.standby.enabled != options_.standby.enabled ||
      opts.standby.ownership_strength != options_.standby.ownership_strength ||
      opts.standby.liveliness_lease_s != options_.standby.liveliness_lease_s)
    spdlog::warn("reload: changes to node.{{name, domain_id, topic_prefix, qos_file, dispatch, queue_depth, "
                 "max_hits, prewarm_lead_s, standby}} "
                 "need a restart; keeping the running values");
  {
    std::lock_guard<std::mutex> l(opt_m_);
    if (opts.log_level != options_.log_level) {
      SetLogLevel(opts.log_level);
      options_.log_level = opts.log_level;
    }
    options_.max_strobe_spread_ns = opts.max_strobe_spread_ns;
    options_.health_period_s = opts.health_period_s;
    options_.timing_deadline_s = opts.timing_deadline_s;
  }
  health_period_s_ = opts.health_period_s;
  deadline_ns_ = DeadlineNs(opts);
  opts.max_hits = options_.max_hits;
  hosts_.push_back(host);
  spdlog::info("reload: plugins available: {}", host->AvailableList());
  Apply(cfg, std::move(pipelines), opts);
  health_.OnReload(true, "reloaded " + (cfg.path.empty() ? std::string("configuration") : cfg.path));
  return true;
}

std::shared_ptr<const SampleValidator> NodeCore::validator() const {
  std::lock_guard<std::mutex> l(vm_);
  return validator_;
}

void NodeCore::OnTiming(const TimingSample& s) {
  if (!started_) return;
  uint64_t total = 0;
  if (const uint64_t gap = health_.OnSample(s.transmitter_id, s.sweep, &total, SteadyNowNs())) {
    if (total <= 10 * gap || total % 100 < gap)
      spdlog::warn("transmitter {}: {} sweep(s) missing before sweep {} ({} so far): lost before the node",
                   s.transmitter_id, gap, s.sweep, total);
  }
  const auto v = validator();
  const RejectReason r = v->Check(s, &reject_.message);
  if (r == RejectReason::NONE && dispatcher_->Submit(s)) return;
  if (r == RejectReason::UNKNOWN_TRANSMITTER || r == RejectReason::NONE) {
    OnUnknownTransmitter(s.transmitter_id, s.sweep);
    return;
  }
  const uint64_t n = health_.OnReject(s.transmitter_id, r, reject_.message);
  if (n <= 10 || n % 100 == 0)
    spdlog::warn("transmitter {} sweep {}: rejected ({} so far): {}", s.transmitter_id, s.sweep, n, reject_.message);
  reject_.transmitter_id = s.transmitter_id;
  reject_.sweep = s.sweep;
  reject_.source_stamp_ns = s.source_stamp_ns;
  reject_.taken_ns = s.taken_ns;
  reject_.t0_ns = s.hits.empty() ? 0 : s.hits[0].t0;
  reject_.status = SolveStatus::INVALID_INPUT;
  reject_.chain = ChainOf(s.transmitter_id);
  reject_.pose = Pose();
  reject_.covariance.setZero();
  reject_.residual_rms_rad = 0;
  reject_.receivers_used = 0;
  reject_.solve_ns = 0;
  sink_->Publish(reject_);
  health_.OnPose(s.transmitter_id, SolveStatus::INVALID_INPUT, 0, false);
}

void NodeCore::OnUnknownTransmitter(int id, int64_t sweep) {
  // Not ours: counted and logged at most once a second, but no pose: a pose
  // would register a pose-writer instance per id, and a storm of ids would
  // use them all up.
  static const std::string kNone;
  const uint64_t n = health_.OnReject(id, RejectReason::UNKNOWN_TRANSMITTER, kNone);
  if (unknown_log_.Allow(SteadyNowNs()))
    spdlog::warn("transmitter {} sweep {}: not configured, ignored ({} samples of unconfigured transmitters so far; "
                 "this line at most once a second)",
                 id, sweep, n);
}

void NodeCore::OnRate(const RateBatch& b) {
  if (!started_) return;
  const size_t n = b.samples.size();
  if (!KnowsTransmitter(b.transmitter_id)) {
    const uint64_t k = health_.OnRates(b.transmitter_id, n, n);
    if (rate_log_.Allow(SteadyNowNs()))
      spdlog::warn("gyro samples of transmitter {}: not configured, ignored ({} invalid or unconfigured gyro samples "
                   "so far; this line at most once a second)",
                   b.transmitter_id, k);
    return;
  }
  // In chunks on the stack: no allocation, any thread.
  constexpr size_t kChunk = 64;
  TimedRate ok[kChunk];
  uint64_t bad = 0;
  std::string why;
  size_t first_bad = n;
  for (size_t i = 0; i < n;) {
    size_t m = 0;
    for (; i < n && m < kChunk; ++i) {
      if (CheckRateSample(b.samples[i], first_bad == n ? &why : nullptr))
        ok[m++] = b.samples[i];
      else if (++bad == 1)
        first_bad = i;
    }
    dispatcher_->SubmitRates(b.transmitter_id, ok, m);
  }
  const uint64_t k = health_.OnRates(b.transmitter_id, n, bad);
  if (bad && rate_log_.Allow(SteadyNowNs()))
    spdlog::warn("transmitter {}: {} of {} gyro samples rejected ({} so far); sample {}: {}", b.transmitter_id, bad, n,
                 k, first_bad, why);
}

void NodeCore::Stop() {
  {
    std::lock_guard<std::mutex> l(dl_m_);
    dl_stop_ = true;
  }
  dl_cv_.notify_all();
  if (dl_thread_.joinable()) dl_thread_.join();
  if (dispatcher_) dispatcher_->Stop();
}

}  // namespace lps::node
