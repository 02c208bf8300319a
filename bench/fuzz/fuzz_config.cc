// libFuzzer harness 2: the YAML configuration. The input is the text of a
// configuration file:
//   lps::ParseConfig (everything but `node:`), then, on success,
//   lps::node::ParseNodeOptions (the `node:` section; node_options.cc has no
//   DDS dependency: it is part of lps_node_core),
//   a SampleValidator built from it, and every transmitter's Pipeline built
//   with the plugins of the build tree (solver_options reach the plugins'
//   option parsers). The configuration's own plugin_dir is never loaded.
//
// Expected outcomes are success or lps::ConfigError (for Pipeline::Create:
// nullptr with a message). Any other exception escaping, or a sanitizer
// report, is a finding.
#include "fuzz_util.h"

#include <lps/config.h>
#include <lps/pipeline.h>
#include <lps/plugin_host.h>
#include <lps_node/node_options.h>
#include <lps_node/validator.h>

#include <cstddef>
#include <cstdint>
#include <string>

namespace {

const lps::PluginHost& Host() {
  static const lps::PluginHost* host = [] {
    auto* h = new lps::PluginHost();
    std::string e;
    h->LoadDirectory(lps::PluginHost::DefaultPluginDir(), &e);
    LPS_FUZZ_CHECK(!h->Available().empty(), "no solver plugins in %s: %s", lps::PluginHost::DefaultPluginDir().c_str(),
                   e.c_str());
    return h;
  }();
  return *host;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const lps::PluginHost& host = Host();
  const std::string text(reinterpret_cast<const char*>(data), size);
  lps::Config cfg;
  try {
    cfg = lps::ParseConfig(text, "<fuzz>");
  } catch (const lps::ConfigError& e) {
    LPS_FUZZ_CHECK(std::string(e.what()).rfind("<fuzz>", 0) == 0, "error does not name the file: %s", e.what());
    return 0;
  }
  LPS_FUZZ_CHECK(!cfg.transmitters.empty() && cfg.landmarks.size() > 0, "accepted an empty configuration");
  for (const auto& t : cfg.transmitters)
    LPS_FUZZ_CHECK(std::isfinite(t.calib.omega) && t.calib.omega > 0, "transmitter %d omega %g", t.calib.id,
                   t.calib.omega);
  try {
    const lps::node::NodeOptions o = lps::node::ParseNodeOptions(cfg);
    LPS_FUZZ_CHECK(o.max_hits >= 1 && o.max_hits <= lps::node::kMaxHitsLimit && o.queue_depth >= 1, "node options out of range");
  } catch (const lps::ConfigError& e) {
    LPS_FUZZ_CHECK(std::string(e.what()).find("node") != std::string::npos, "node error without field: %s", e.what());
  }
  lps::node::SampleValidator v(cfg, lps::node::ValidatorLimits{});
  for (const auto& t : cfg.transmitters) {
    LPS_FUZZ_CHECK(v.KnowsTransmitter(t.calib.id), "validator does not know transmitter %d", t.calib.id);
    std::string e;
    auto p = lps::Pipeline::Create(host, t, cfg, &e);
    if (!p) LPS_FUZZ_CHECK(!e.empty(), "pipeline of transmitter %d failed without a message", t.calib.id);
  }
  return 0;
}
