#include <lps_node/node_options.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <set>
#include <sstream>

namespace lps::node {

namespace {

namespace fs = std::filesystem;

[[noreturn]] void Fail(const Config& cfg, const YAML::Node& n, const std::string& field, const std::string& what) {
  std::ostringstream os;
  os << (cfg.path.empty() ? std::string("<config>") : cfg.path);
  if (n.IsDefined() && n.Mark().line >= 0) os << ":" << n.Mark().line + 1;
  os << ": node" << (field.empty() ? "" : ".") << field << ": " << what;
  throw ConfigError(os.str());
}

std::string Str(const Config& cfg, const YAML::Node& n, const std::string& f) {
  if (!n.IsScalar()) Fail(cfg, n, f, "expected a string");
  return n.Scalar();
}

int64_t Int(const Config& cfg, const YAML::Node& n, const std::string& f, int64_t lo, int64_t hi) {
  if (!n.IsScalar()) Fail(cfg, n, f, "expected an integer");
  int64_t v = 0;
  try {
    v = n.as<int64_t>();
  } catch (const YAML::BadConversion&) {
    Fail(cfg, n, f, "expected an integer, got '" + n.Scalar() + "'");
  }
  if (v < lo || v > hi) Fail(cfg, n, f, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return v;
}

double Double(const Config& cfg, const YAML::Node& n, const std::string& f, double lo, double hi) {
  if (!n.IsScalar()) Fail(cfg, n, f, "expected a number");
  double v = 0;
  try {
    v = n.as<double>();
  } catch (const YAML::BadConversion&) {
    Fail(cfg, n, f, "expected a number, got '" + n.Scalar() + "'");
  }
  if (!(v >= lo && v <= hi)) {
    std::ostringstream os;
    os << "must be in [" << lo << ", " << hi << "]";
    Fail(cfg, n, f, os.str());
  }
  return v;
}

bool Bool(const Config& cfg, const YAML::Node& n, const std::string& f) {
  if (!n.IsScalar()) Fail(cfg, n, f, "expected true or false");
  bool v = false;
  try {
    v = n.as<bool>();
  } catch (const YAML::BadConversion&) {
    Fail(cfg, n, f, "expected true or false, got '" + n.Scalar() + "'");
  }
  return v;
}

void CheckKeys(const Config& cfg, const YAML::Node& map, const std::string& field, const std::set<std::string>& ok) {
  if (!map.IsMap()) Fail(cfg, map, field, "expected a mapping");
  for (const auto& kv : map) {
    if (!kv.first.IsScalar()) Fail(cfg, kv.first, field, "keys must be plain strings");
    const std::string k = kv.first.Scalar();
    if (!ok.count(k)) {
      std::string list;
      for (const auto& a : ok) list += (list.empty() ? "" : ", ") + a;
      Fail(cfg, kv.first, field.empty() ? k : field + "." + k, "unknown key (allowed: " + list + ")");
    }
  }
}

}  // namespace

const char* DispatchModeName(DispatchMode m) {
  switch (m) {
    case DispatchMode::INLINE: return "inline";
    case DispatchMode::POOL: return "pool";
    case DispatchMode::WORKER: break;
  }
  return "worker";
}

bool ParseDispatchMode(const std::string& s, DispatchMode* m) {
  if (s == "worker") return *m = DispatchMode::WORKER, true;
  if (s == "inline") return *m = DispatchMode::INLINE, true;
  if (s == "pool") return *m = DispatchMode::POOL, true;
  return false;
}

static NodeOptions ParseNodeOptionsUnchecked(const Config& cfg);

std::string Ros2Options::RosPoseTopic(int id) const {
  return (ns == "/" ? std::string() : ns) + "/tx" + std::to_string(id) + "/pose";
}
std::string Ros2Options::RosTwistTopic(int id) const {
  return (ns == "/" ? std::string() : ns) + "/tx" + std::to_string(id) + "/twist";
}
std::string Ros2Options::RosImuTopic(int id) const {
  return (ns == "/" ? std::string() : ns) + "/tx" + std::to_string(id) + "/imu";
}
std::string Ros2Options::ChildFrame(int id) const {
  std::string s = child_frame_id;
  for (size_t at = s.find("{id}"); at != std::string::npos; at = s.find("{id}", at))
    s.replace(at, 4, std::to_string(id));
  return s;
}

namespace {

// ROS 2 name rules (design.ros2.org "Topic and Service name mapping"): a
// fully qualified namespace starts with '/', has tokens of [A-Za-z0-9_]
// that do not start with a digit, no empty token, no trailing '/'.
void CheckNamespace(const Config& cfg, const YAML::Node& n, const std::string& ns) {
  const std::string f = "ros2.namespace";
  if (ns.empty() || ns[0] != '/') Fail(cfg, n, f, "'" + ns + "' must start with '/' (e.g. /lps; / for none)");
  if (ns == "/") return;
  if (ns.back() == '/') Fail(cfg, n, f, "'" + ns + "' must not end with '/'");
  if (ns.size() > 200) Fail(cfg, n, f, "longer than 200 characters");
  size_t tok = 1;
  for (size_t i = 1; i <= ns.size(); ++i) {
    if (i == ns.size() || ns[i] == '/') {
      if (i == tok) Fail(cfg, n, f, "'" + ns + "' has an empty token ('//')");
      if (std::isdigit(static_cast<unsigned char>(ns[tok])))
        Fail(cfg, n, f, "'" + ns + "': a token must not start with a digit");
      tok = i + 1;
      continue;
    }
    const unsigned char c = static_cast<unsigned char>(ns[i]);
    if (!std::isalnum(c) && c != '_')
      Fail(cfg, n, f, "'" + ns + "': only letters, digits, '_' and '/' are allowed");
  }
}

// tf2 frame ids: not empty, no leading '/', no whitespace, at most 255
// characters (the bound of the node's preallocated ROS 2 samples).
void CheckFrame(const Config& cfg, const YAML::Node& n, const std::string& f, const std::string& v) {
  if (v.empty()) Fail(cfg, n, f, "must not be empty");
  if (v.size() > 255) Fail(cfg, n, f, "longer than 255 characters");
  if (v[0] == '/') Fail(cfg, n, f, "'" + v + "' must not start with '/' (tf2 frame ids have no leading slash)");
  for (char c : v)
    if (std::isspace(static_cast<unsigned char>(c)) || std::iscntrl(static_cast<unsigned char>(c)))
      Fail(cfg, n, f, "'" + v + "' contains whitespace or a control character");
}

}  // namespace

static void ParseRos2(const Config& cfg, const YAML::Node& r, Ros2Options* o) {
  if (r.IsNull()) {  // `ros2:` with nothing under it: on, with the defaults
    o->enabled = true;
  } else {
    CheckKeys(cfg, r, "ros2", {"enabled", "namespace", "frame_id", "child_frame_id", "publish_twist", "publish_tf",
                            "imu_input"});
    o->enabled = r["enabled"] ? Bool(cfg, r["enabled"], "ros2.enabled") : true;
    if (r["namespace"]) o->ns = Str(cfg, r["namespace"], "ros2.namespace");
    CheckNamespace(cfg, r["namespace"] ? r["namespace"] : r, o->ns);
    if (r["frame_id"]) o->frame_id = Str(cfg, r["frame_id"], "ros2.frame_id");
    CheckFrame(cfg, r["frame_id"] ? r["frame_id"] : r, "ros2.frame_id", o->frame_id);
    if (r["child_frame_id"]) o->child_frame_id = Str(cfg, r["child_frame_id"], "ros2.child_frame_id");
    const YAML::Node cn = r["child_frame_id"] ? r["child_frame_id"] : r;
    CheckFrame(cfg, cn, "ros2.child_frame_id", o->child_frame_id);
    if (o->child_frame_id.find("{id}") == std::string::npos && cfg.transmitters.size() > 1)
      Fail(cfg, cn, "ros2.child_frame_id",
           "'" + o->child_frame_id + "' must contain {id}: " + std::to_string(cfg.transmitters.size()) +
               " transmitters are configured and each needs its own frame");
    if (r["publish_twist"]) o->publish_twist = Bool(cfg, r["publish_twist"], "ros2.publish_twist");
    if (r["publish_tf"]) o->publish_tf = Bool(cfg, r["publish_tf"], "ros2.publish_tf");
    if (r["imu_input"]) o->imu_input = Bool(cfg, r["imu_input"], "ros2.imu_input");
  }
  for (const auto& t : cfg.transmitters) {
    if (o->ChildFrame(t.calib.id) == o->frame_id)
      Fail(cfg, r, "ros2.child_frame_id", "transmitter " + std::to_string(t.calib.id) + "'s frame '" +
                                              o->frame_id + "' is frame_id itself");
    o->transmitter_ids.push_back(t.calib.id);
  }
}

static void ParseShard(const Config& cfg, const YAML::Node& s, ShardOptions* o) {
  CheckKeys(cfg, s, "shard", {"ids", "ranges"});
  if (!s["ids"] && !s["ranges"]) Fail(cfg, s, "shard", "needs ids: [..] and/or ranges: [[first, last], ..]");
  o->enabled = true;
  const int64_t kMaxId = 2147483647;
  if (s["ids"]) {
    const YAML::Node l = s["ids"];
    if (!l.IsSequence()) Fail(cfg, l, "shard.ids", "expected a list of transmitter ids, e.g. [1, 2, 5]");
    for (size_t i = 0; i < l.size(); ++i) {
      const std::string f = "shard.ids[" + std::to_string(i) + "]";
      const int id = static_cast<int>(Int(cfg, l[i], f, 0, kMaxId));
      if (std::find(o->ids.begin(), o->ids.end(), id) != o->ids.end())
        Fail(cfg, l[i], f, "transmitter " + std::to_string(id) + " listed twice");
      o->ids.push_back(id);
    }
  }
  if (s["ranges"]) {
    const YAML::Node l = s["ranges"];
    if (!l.IsSequence()) Fail(cfg, l, "shard.ranges", "expected a list of [first, last] pairs, e.g. [[1, 250]]");
    for (size_t i = 0; i < l.size(); ++i) {
      const std::string f = "shard.ranges[" + std::to_string(i) + "]";
      if (!l[i].IsSequence() || l[i].size() != 2)
        Fail(cfg, l[i], f, "expected [first, last] (two transmitter ids, inclusive)");
      const int a = static_cast<int>(Int(cfg, l[i][0], f + "[0]", 0, kMaxId));
      const int b = static_cast<int>(Int(cfg, l[i][1], f + "[1]", 0, kMaxId));
      if (a > b) Fail(cfg, l[i], f, "first " + std::to_string(a) + " is above last " + std::to_string(b));
      for (size_t j = 0; j < o->ranges.size(); ++j)
        if (a <= o->ranges[j].second && o->ranges[j].first <= b)
          Fail(cfg, l[i], f, "overlaps shard.ranges[" + std::to_string(j) + "]");
      o->ranges.emplace_back(a, b);
    }
  }
}

static void ParseStandby(const Config& cfg, const YAML::Node& s, StandbyOptions* o) {
  CheckKeys(cfg, s, "standby", {"ownership_strength", "liveliness_lease_s"});
  if (!s["ownership_strength"])
    Fail(cfg, s, "standby.ownership_strength",
         "required: the pose writer's OWNERSHIP strength (the higher of the pair serves, the other stands by)");
  o->enabled = true;
  o->ownership_strength = static_cast<int32_t>(Int(cfg, s["ownership_strength"], "standby.ownership_strength", 0, 2147483647));
  o->liveliness_lease_s = 0.05;
  if (s["liveliness_lease_s"])
    o->liveliness_lease_s = Double(cfg, s["liveliness_lease_s"], "standby.liveliness_lease_s", 0.005, 10);
}

bool ShardOptions::Contains(int id) const {
  if (!enabled) return true;
  for (int i : ids)
    if (i == id) return true;
  for (const auto& [a, b] : ranges)
    if (id >= a && id <= b) return true;
  return false;
}

bool ShardOptions::ServedElsewhere(int id) const {
  return std::binary_search(served_elsewhere.begin(), served_elsewhere.end(), id);
}

std::string ShardOptions::Describe() const {
  if (!enabled) return "all configured transmitters";
  std::string s;
  if (!ids.empty()) {
    s += "ids [";
    for (size_t i = 0; i < ids.size(); ++i) s += (i ? ", " : "") + std::to_string(ids[i]);
    s += "]";
  }
  if (!ranges.empty()) {
    s += std::string(s.empty() ? "" : ", ") + "ranges [";
    for (size_t i = 0; i < ranges.size(); ++i)
      s += (i ? ", " : "") + std::to_string(ranges[i].first) + "-" + std::to_string(ranges[i].second);
    s += "]";
  }
  return s;
}

std::vector<int> ApplyShard(NodeOptions* opt, Config* cfg) {
  std::vector<int> out;
  if (!opt->shard.enabled) return out;
  std::vector<TransmitterConfig> keep;
  for (auto& t : cfg->transmitters) {
    if (opt->shard.Contains(t.calib.id))
      keep.push_back(std::move(t));
    else
      out.push_back(t.calib.id);
  }
  if (keep.empty()) {
    const YAML::Node s = cfg->node.IsMap() ? cfg->node["shard"] : YAML::Node();
    Fail(*cfg, s, "shard",
         opt->shard.Describe() + " matches none of the " + std::to_string(cfg->transmitters.size()) +
             " configured transmitters");
  }
  cfg->transmitters = std::move(keep);
  opt->shard.served_elsewhere = out;
  std::sort(opt->shard.served_elsewhere.begin(), opt->shard.served_elsewhere.end());
  auto& r = opt->ros2.transmitter_ids;
  r.erase(std::remove_if(r.begin(), r.end(), [&](int id) { return !opt->shard.Contains(id); }), r.end());
  return out;
}

NodeOptions ParseNodeOptions(const Config& cfg) {
  // Only ConfigError leaves: anything else yaml-cpp might still throw on a
  // malformed section is turned into one (a reload must never abort).
  try {
    return ParseNodeOptionsUnchecked(cfg);
  } catch (const ConfigError&) {
    throw;
  } catch (const YAML::Exception& e) {
    throw ConfigError((cfg.path.empty() ? std::string("<config>") : cfg.path) +
                      (e.mark.is_null() ? std::string() : ":" + std::to_string(e.mark.line + 1)) +
                      ": node: malformed section: " + e.msg);
  } catch (const std::exception& e) {
    throw ConfigError((cfg.path.empty() ? std::string("<config>") : cfg.path) + ": node: malformed section: " +
                      e.what());
  }
}

static NodeOptions ParseNodeOptionsUnchecked(const Config& cfg) {
  NodeOptions o;
  const fs::path base = cfg.path.empty() || cfg.path[0] == '<' ? fs::path() : fs::path(cfg.path).parent_path();
  const YAML::Node n = cfg.node;
  bool have_qos = false;
  if (n.IsDefined() && !n.IsNull()) {
    if (!n.IsMap()) {
      std::ostringstream os;
      os << (cfg.path.empty() ? std::string("<config>") : cfg.path) << ":" << n.Mark().line + 1
         << ": node: expected a mapping";
      throw ConfigError(os.str());
    }
    CheckKeys(cfg, n, "",
              {"name", "domain_id", "topic_prefix", "qos_file", "profiles", "dispatch", "queue_depth", "pool_threads", "max_hits",
               "max_strobe_spread_ns", "health_period_s", "timing_deadline_s", "prewarm_lead_s", "max_rate_factor",
               "rate_input", "log_level", "ros2", "shard", "standby", "security"});
    if (n["name"]) {
      o.name = Str(cfg, n["name"], "name");
      if (o.name.empty() || o.name.size() > 63) Fail(cfg, n["name"], "name", "must be 1-63 characters");
    }
    if (n["domain_id"]) o.domain_id = static_cast<int>(Int(cfg, n["domain_id"], "domain_id", 0, 232));
    if (n["topic_prefix"]) o.topic_prefix = Str(cfg, n["topic_prefix"], "topic_prefix");
    if (n["qos_file"]) {
      o.qos_file = Str(cfg, n["qos_file"], "qos_file");
      have_qos = true;
      if (!o.qos_file.empty()) {
        fs::path p(o.qos_file);
        if (p.is_relative()) p = base / p;
        o.qos_file = p.lexically_normal().string();
        std::error_code ec;
        if (!fs::exists(o.qos_file, ec)) Fail(cfg, n["qos_file"], "qos_file", "no such file: " + o.qos_file);
      }
    }
    if (n["profiles"]) {
      const YAML::Node p = n["profiles"];
      CheckKeys(cfg, p, "profiles",
                {"participant", "timing_reader", "timing_writer", "pose_writer", "pose_reader", "health_writer",
                 "health_reader", "truth_writer", "truth_reader", "rate_writer", "rate_reader", "ros2_writer",
                 "ros2_tf_writer", "ros2_imu_reader", "pose_writer_exclusive", "pose_reader_exclusive"});
      auto get = [&](const char* k, std::string* v) {
        if (p[k]) *v = Str(cfg, p[k], std::string("profiles.") + k);
      };
      get("participant", &o.profiles.participant);
      get("timing_reader", &o.profiles.timing_reader);
      get("timing_writer", &o.profiles.timing_writer);
      get("pose_writer", &o.profiles.pose_writer);
      get("pose_reader", &o.profiles.pose_reader);
      get("pose_writer_exclusive", &o.profiles.pose_writer_exclusive);
      get("pose_reader_exclusive", &o.profiles.pose_reader_exclusive);
      get("health_writer", &o.profiles.health_writer);
      get("health_reader", &o.profiles.health_reader);
      get("truth_writer", &o.profiles.truth_writer);
      get("truth_reader", &o.profiles.truth_reader);
      get("rate_writer", &o.profiles.rate_writer);
      get("rate_reader", &o.profiles.rate_reader);
      get("ros2_writer", &o.profiles.ros2_writer);
      get("ros2_tf_writer", &o.profiles.ros2_tf_writer);
      get("ros2_imu_reader", &o.profiles.ros2_imu_reader);
    }
    if (n["dispatch"]) {
      const std::string d = Str(cfg, n["dispatch"], "dispatch");
      if (!ParseDispatchMode(d, &o.dispatch))
        Fail(cfg, n["dispatch"], "dispatch", "unknown mode '" + d + "' (worker, inline, pool)");
    }
    if (n["queue_depth"]) o.queue_depth = static_cast<int>(Int(cfg, n["queue_depth"], "queue_depth", 1, 1024));
    if (n["pool_threads"]) o.pool_threads = static_cast<int>(Int(cfg, n["pool_threads"], "pool_threads", 0, 256));
    if (n["max_hits"]) o.max_hits = static_cast<int>(Int(cfg, n["max_hits"], "max_hits", 1, kMaxHitsLimit));
    if (n["max_strobe_spread_ns"])
      o.max_strobe_spread_ns = Int(cfg, n["max_strobe_spread_ns"], "max_strobe_spread_ns", 0, 1000000000);
    if (n["health_period_s"]) o.health_period_s = Double(cfg, n["health_period_s"], "health_period_s", 0.01, 3600);
    if (n["timing_deadline_s"])
      o.timing_deadline_s = Double(cfg, n["timing_deadline_s"], "timing_deadline_s", 0, 3600);
    if (n["prewarm_lead_s"]) o.prewarm_lead_s = Double(cfg, n["prewarm_lead_s"], "prewarm_lead_s", 0, 0.1);
    if (n["max_rate_factor"])
      o.max_rate_factor = Double(cfg, n["max_rate_factor"], "max_rate_factor", 0, 1000);
    if (n["rate_input"]) o.rate_input = Bool(cfg, n["rate_input"], "rate_input");
    if (n["log_level"]) {
      o.log_level = Str(cfg, n["log_level"], "log_level");
      static const std::set<std::string> levels = {"trace", "debug", "info", "warn", "error", "critical", "off"};
      if (!levels.count(o.log_level))
        Fail(cfg, n["log_level"], "log_level", "unknown level '" + o.log_level + "' (trace, debug, info, warn, error)");
    }
  }
  if (n.IsDefined() && n.IsMap() && n["ros2"]) ParseRos2(cfg, n["ros2"], &o.ros2);
  if (n.IsDefined() && n.IsMap() && n["security"]) ParseSecurityOptions(cfg, n["security"], base, &o.security);
  if (n.IsDefined() && n.IsMap() && n["shard"]) ParseShard(cfg, n["shard"], &o.shard);
  if (n.IsDefined() && n.IsMap() && n["standby"]) {
    ParseStandby(cfg, n["standby"], &o.standby);
    if (o.ros2.enabled)
      Fail(cfg, n["standby"], "standby",
           "cannot be combined with node.ros2: ROS 2 subscribers request SHARED ownership, so both nodes of the pair "
           "would publish every pose on the ROS 2 topics; run the ROS 2 output from one node without standby "
           "(docs/node.md, Hot standby)");
  }
  if (!have_qos && !base.empty()) {
    std::error_code ec;
    const fs::path beside = base / "lps_qos.xml";
    if (fs::exists(beside, ec)) o.qos_file = beside.lexically_normal().string();
  }
  return o;
}

}  // namespace lps::node
