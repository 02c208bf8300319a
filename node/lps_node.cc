// lps_node --config <file>: the LPS DDS node. Subscribes to
// <prefix>timing, validates every sample, solves each transmitter's
// revolutions on its own worker with the chain its configuration names,
// publishes <prefix>pose and <prefix>health.
//
// Signals: SIGHUP reloads the configuration (validated fully first; on error
// the running chains stay), SIGINT/SIGTERM shut down cleanly.
//
// Body mode: when the configuration is a site of fixed transmitters
// (`geometry: fixed_transmitters`, docs/bodies.md), the node subscribes to
// <prefix>angles instead and publishes <prefix>body_pose (BodyNode); its
// `node:` section is the same as above. SIGHUP does not reload a site.
#include <lps/site.h>
#include <lps_node/body_node.h>
#include <lps_node/dds_node.h>
#include <lps_node/node_core.h>
#include <lps_node/security_cli.h>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include <yaml-cpp/yaml.h>

#include <csignal>
#include <functional>
#include <pthread.h>

namespace {

// The node serving a site of fixed transmitters and tracked bodies until
// SIGINT or SIGTERM; the process's exit code.
int RunBodyMode(const std::string& config, const std::function<void(lps::Config*)>& overrides, sigset_t* set) {
  lps::SiteConfig site;
  lps::node::NodeOptions opt;
  try {
    site = lps::LoadSite(config);
    // The site's `node:` section, read as a configuration's (qos_file relative to the file, ...).
    lps::Config node_cfg;
    node_cfg.path = config;
    const YAML::Node root = YAML::LoadFile(config);
    if (root["node"]) node_cfg.node = root["node"];
    overrides(&node_cfg);
    opt = lps::node::ParseNodeOptions(node_cfg);
  } catch (const std::exception& e) {
    spdlog::critical("{}", e.what());
    return 2;
  }
  if (!lps::node::SetLogLevel(opt.log_level)) {
    spdlog::critical("unknown log level '{}'", opt.log_level);
    return 2;
  }
  spdlog::info("lps_node: site configuration {} (body mode)", config);
  std::string err;
  auto node = lps::node::BodyNode::Create(opt, std::move(site), &err);
  if (!node) {
    spdlog::critical("DDS: {}", err);
    return 1;
  }
  if (!node->StartInput(&err)) {
    spdlog::critical("DDS: {}", err);
    return 1;
  }
  spdlog::info("lps_node running (SIGINT/SIGTERM stop)");
  for (;;) {
    int sig = 0;
    if (sigwait(set, &sig) != 0) continue;
    if (sig == SIGHUP) {
      spdlog::warn("SIGHUP: a site configuration is not reloaded; restart the node to apply {}", config);
      continue;
    }
    spdlog::info("{}: shutting down", sig == SIGINT ? "SIGINT" : "SIGTERM");
    break;
  }
  node->StopInput();
  spdlog::info("served {}; {} pose writes failed", node->core().Summary(), node->pose_writes_failed());
  node.reset();
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"LPS pose node: timing in, pose out over DDS (Fast DDS)"};
  std::string config = lps::DefaultConfigPath();
  int domain = -1;
  std::string level;
  bool allow_plugin_dir = false;
  app.add_flag("--allow-plugin-dir", allow_plugin_dir,
               "load plugins from the configuration's plugin_dir (default: only from the build or install plugin "
               "directory; loading a library runs its code)");
  app.add_option("-c,--config", config, "configuration YAML (default: " + config + ")");
  app.add_option("-d,--domain", domain, "DDS domain id (overrides node.domain_id)");
  app.add_option("--log-level", level, "trace, debug, info, warn, error (overrides node.log_level)");
  lps::node::SecurityFlags security;
  lps::node::AddSecurityFlags(app, &security);
  CLI11_PARSE(app, argc, argv);

  // Signals are taken synchronously by the main thread only: block them
  // before any other thread (DDS, workers) exists.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);

  spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");
  // The command line's overrides, into the `node:` section (a section that
  // is not a mapping is left alone: ParseNodeOptions rejects it).
  const auto overrides = [&](lps::Config* c) {
    if (!c->node.IsDefined() || c->node.IsNull()) c->node = YAML::Node(YAML::NodeType::Map);
    if (!c->node.IsMap()) return;
    if (domain >= 0) c->node["domain_id"] = domain;
    if (!level.empty()) c->node["log_level"] = level;
    security.Apply(c);
  };
  if (lps::IsSiteConfigFile(config)) return RunBodyMode(config, overrides, &set);
  lps::Config cfg;
  lps::node::NodeOptions opt;
  try {
    cfg = lps::LoadConfig(config);
    overrides(&cfg);
    opt = lps::node::ParseNodeOptions(cfg);
    const size_t configured = cfg.transmitters.size();
    const std::vector<int> outside = lps::node::ApplyShard(&opt, &cfg);
    if (opt.shard.enabled) {
      std::string served, other;
      for (const auto& t : cfg.transmitters) served += (served.empty() ? "" : ", ") + std::to_string(t.calib.id);
      for (size_t i = 0; i < outside.size() && i < 20; ++i) other += (i ? ", " : "") + std::to_string(outside[i]);
      if (outside.size() > 20) other += ", ...";
      spdlog::info("shard {}: serving {} of the {} configured transmitters ({}); not served here: {}",
                   opt.shard.Describe(), cfg.transmitters.size(), configured, served,
                   outside.empty() ? std::string("none") : other);
    }
  } catch (const std::exception& e) {  // ConfigError, or anything else a malformed file raises
    spdlog::critical("{}", e.what());
    return 2;
  }
  if (!lps::node::SetLogLevel(opt.log_level)) {
    spdlog::critical("unknown log level '{}'", opt.log_level);
    return 2;
  }
  spdlog::info("lps_node: configuration {}", config);

  std::string err;
  auto dds = lps::node::DdsNode::Create(opt, &err);
  if (!dds) {
    spdlog::critical("DDS: {}", err);
    return 1;
  }
  if (const std::string e = dds->LimitsError(cfg.transmitters.size()); !e.empty()) {
    spdlog::critical("{}: {}", config, e);
    return 2;
  }
  lps::node::NodeCore core(dds.get());
  core.AllowConfiguredPluginDir(allow_plugin_dir);
  if (!core.Start(cfg, &err)) {
    spdlog::critical("{}", err);
    return 2;
  }
  if (!dds->StartInput(&core, &err)) {
    spdlog::critical("DDS: {}", err);
    return 1;
  }
  spdlog::info("lps_node running (SIGHUP reloads {}, SIGINT/SIGTERM stop)", config);

  for (;;) {
    int sig = 0;
    if (sigwait(&set, &sig) != 0) continue;
    if (sig == SIGHUP) {
      spdlog::info("SIGHUP: reloading {}", config);
      try {
        lps::Config next = lps::LoadConfig(config);
        overrides(&next);
        lps::node::NodeOptions next_opt = lps::node::ParseNodeOptions(next);
        next_opt.shard = opt.shard;  // a changed shard needs a restart (NodeCore::Reload says so)
        lps::node::ApplyShard(&next_opt, &next);
        if (const std::string e = dds->LimitsError(next.transmitters.size()); !e.empty()) {
          core.health().OnReload(false, e);
          spdlog::error("reload rejected, keeping the running chains: {}: {}", config, e);
          continue;
        }
        if (core.Reload(next, &err)) spdlog::info("reload applied");
      } catch (const std::exception& e) {  // whatever the file holds, the running chains stay
        err = e.what();
        core.health().OnReload(false, err);
        spdlog::error("reload rejected, keeping the running chains: {}", err);
      }
      continue;
    }
    spdlog::info("{}: shutting down", sig == SIGINT ? "SIGINT" : "SIGTERM");
    break;
  }
  dds->StopInput();  // no more samples
  core.Stop();       // workers joined (they publish through dds)
  dds->PublishHealth();
  const auto h = core.health().Snapshot();
  spdlog::info("served {} samples: {} poses, {} rejected, {} dropped stale, {} sweeps missing, deadline misses {} "
               "requested / {} offered",
               h.samples_in, h.poses_out, h.rejected, h.dropped_stale, h.sweeps_missed, h.requested_deadline_missed,
               h.offered_deadline_missed);
  if (opt.shard.enabled)
    spdlog::info("shard {}: {} timing and {} gyro samples of other shards' transmitters dropped by the content filter",
                 opt.shard.Describe(), dds->OutsideShard(), dds->OutsideShardRate());
  if (const std::string lat = dds->LatencySummary(); !lat.empty()) spdlog::info("{}", lat);
  dds.reset();
  return 0;
}
