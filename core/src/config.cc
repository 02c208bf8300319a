#include <lps/config.h>
#include <lps/types.h>

#include "yaml_fields.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

namespace lps {

namespace {

// YAML text of `n` in block style throughout (flow [a, b] and block lists
// emit alike). Modifies n: pass a clone.
std::string Canonical(YAML::Node n) {
  struct Walk {
    static void Block(YAML::Node x) {
      if (x.IsMap() || x.IsSequence()) x.SetStyle(YAML::EmitterStyle::Block);
      if (x.IsMap())
        for (auto kv : x) Block(kv.second);
      else if (x.IsSequence())
        for (auto e : x) Block(e);
    }
  };
  Walk::Block(n);
  return YAML::Dump(n);
}

namespace fs = std::filesystem;

class Parser : public YamlFields {
 public:
  using YamlFields::YamlFields;
  Plane ParsePlane(const YAML::Node& n, const std::string& field) const {
    // sigma_normal_arcsec, sigma_d_mm: the calibration's 1-sigma (written by
    // lps_calibrate; informational, the solvers do not use them).
    CheckKeys(n, field, {"a", "b", "c", "d", "sigma_normal_arcsec", "sigma_d_mm"});
    for (const char* k : {"sigma_normal_arcsec", "sigma_d_mm"})
      if (n[k] && !(Double(n[k], field + "." + k) >= 0)) Fail(n[k], field + "." + k, "must be >= 0");
    Plane p;
    p.n = Vec3(Double(Required(n, "a", field), field + ".a"), Double(Required(n, "b", field), field + ".b"),
               Double(Required(n, "c", field), field + ".c"));
    p.d = Double(Required(n, "d", field), field + ".d");
    const double len = p.n.norm();
    // The paper's normals are unit to 3e-9; anything further than 1e-6 from
    // unit is a typo or a different convention, not rounding.
    if (!(std::fabs(len - 1.0) <= 1e-6)) {
      std::ostringstream os;
      os.precision(10);
      os << "plane normal (a, b, c) has length " << len << ", expected 1 within 1e-6";
      Fail(n, field, os.str());
    }
    p.n /= len;
    p.d /= len;
    return p;
  }

  // landmarks[i].survey (fixed | approximate, default fixed) and sigma_mm
  // (one number or [sx, sy, sz], each > 0; only with survey: approximate).
  LandmarkSurvey ParseSurvey(const YAML::Node& l, const std::string& f) const {
    LandmarkSurvey s;
    s.line = l.Mark().line + 1;
    if (l["survey"]) {
      const std::string k = String(l["survey"], f + ".survey");
      if (k == "fixed")
        s.kind = LandmarkSurvey::Kind::kFixed;
      else if (k == "approximate")
        s.kind = LandmarkSurvey::Kind::kApproximate;
      else if (k == "unknown")
        s.kind = LandmarkSurvey::Kind::kUnknown;
      else
        Fail(l["survey"], f + ".survey", "expected fixed, approximate or unknown, got '" + k + "'");
    }
    if (l["sigma_mm"]) {
      const YAML::Node n = l["sigma_mm"];
      const std::string fs = f + ".sigma_mm";
      if (s.kind != LandmarkSurvey::Kind::kApproximate)
        Fail(n, fs, "a sigma needs survey: approximate (a fixed landmark is exact, an unknown one has none)");
      if (n.IsSequence()) {
        if (n.size() != 3) Fail(n, fs, "expected one number or [sx, sy, sz] in millimetres");
        for (int k = 0; k < 3; ++k) s.sigma[k] = Double(n[k], fs + "[" + std::to_string(k) + "]");
      } else {
        s.sigma.setConstant(Double(n, fs));
      }
      if (!(s.sigma.minCoeff() > 0)) Fail(n, fs, "must be > 0");
      s.sigma *= 1e-3;
      s.has_sigma = true;
    }
    return s;
  }

  void ParseOptions(const YAML::Node& n, const std::string& field, std::map<std::string, SolverOptions>* out) const {
    if (!n.IsMap()) Fail(n, field, "expected a mapping of solver name to options");
    for (const auto& kv : n) {
      const std::string solver = Key(kv.first, field);
      const std::string f = field + "." + solver;
      if (!kv.second.IsMap() && !kv.second.IsNull()) Fail(kv.second, f, "expected a mapping of option to value");
      SolverOptions& so = (*out)[solver];
      if (so.solver().empty()) so = SolverOptions(solver);
      so.set_where(file_ + ":" + std::to_string(kv.first.Mark().line + 1));
      if (kv.second.IsNull()) continue;
      for (const auto& o : kv.second) {
        const std::string key = Key(o.first, f);
        if (!o.second.IsScalar()) Fail(o.second, f + "." + key, "expected a scalar value");
        so.Set(key, o.second.Scalar());
      }
    }
  }

  TransmitterConfig ParseTransmitter(const YAML::Node& n, const std::string& field,
                                     const std::map<std::string, SolverOptions>& defaults) const {
    CheckKeys(n, field,
              {"id", "omega_rad_s", "rev_per_s", "omega_tolerance", "planes", "elevation_limits_deg", "sigma_arcsec",
               "height_m", "chain", "solver_options"});
    TransmitterConfig t;
    t.line = n.Mark().line + 1;
    TransmitterCalibration& c = t.calib;
    c.id = Int(Required(n, "id", field), field + ".id");
    if (c.id < 0) Fail(n["id"], field + ".id", "must be >= 0");
    const bool has_w = n["omega_rad_s"].IsDefined(), has_r = n["rev_per_s"].IsDefined();
    if (has_w == has_r) Fail(n, field, "give exactly one of omega_rad_s or rev_per_s");
    c.omega = has_w ? Double(n["omega_rad_s"], field + ".omega_rad_s")
                    : kTwoPi * Double(n["rev_per_s"], field + ".rev_per_s");
    if (!(c.omega > 0))
      Fail(has_w ? n["omega_rad_s"] : n["rev_per_s"], field + (has_w ? ".omega_rad_s" : ".rev_per_s"),
           "rotor speed must be > 0");
    if (n["omega_tolerance"]) {
      c.omega_tolerance = Double(n["omega_tolerance"], field + ".omega_tolerance");
      if (!(c.omega_tolerance >= 0 && c.omega_tolerance < 0.5))
        Fail(n["omega_tolerance"], field + ".omega_tolerance", "must be in [0, 0.5)");
    }
    const YAML::Node planes = Required(n, "planes", field);
    if (!planes.IsSequence() || planes.size() != 2) Fail(planes, field + ".planes", "expected a list of two planes");
    for (int m = 0; m < 2; ++m) c.planes[m] = ParsePlane(planes[m], field + ".planes[" + std::to_string(m) + "]");
    if (n["elevation_limits_deg"]) {
      const YAML::Node e = n["elevation_limits_deg"];
      const std::string f = field + ".elevation_limits_deg";
      if (!e.IsSequence() || e.size() != 2) Fail(e, f, "expected [min, max] in degrees");
      c.elevation_min = Double(e[0], f + "[0]") * kDeg;
      c.elevation_max = Double(e[1], f + "[1]") * kDeg;
      if (!(c.elevation_min < c.elevation_max && c.elevation_min >= -90 * kDeg && c.elevation_max <= 90 * kDeg))
        Fail(e, f, "need -90 <= min < max <= 90");
    }
    if (n["sigma_arcsec"]) {
      c.sigma = Double(n["sigma_arcsec"], field + ".sigma_arcsec") * kArcsec;
      if (!(c.sigma > 0)) Fail(n["sigma_arcsec"], field + ".sigma_arcsec", "must be > 0");
    }
    if (n["height_m"]) c.height = Double(n["height_m"], field + ".height_m");
    t.solver_options = defaults;
    if (n["solver_options"]) ParseOptions(n["solver_options"], field + ".solver_options", &t.solver_options);
    const YAML::Node chain = Required(n, "chain", field);
    if (chain.IsScalar()) {
      t.chain.push_back(chain.Scalar());
    } else if (chain.IsSequence() && chain.size() > 0) {
      for (size_t i = 0; i < chain.size(); ++i)
        t.chain.push_back(String(chain[i], field + ".chain[" + std::to_string(i) + "]"));
    } else {
      Fail(chain, field + ".chain", "expected a solver name or a non-empty list of solver names");
    }
    return t;
  }

  // tracking.tracker: the lps::TrackerOptions fields by name.
  void ParseTracker(const YAML::Node& n, TrackerOptions* o) const {
    const std::string f = "tracking.tracker";
    struct D {
      const char* key;
      double* value;
    };
    const D doubles[] = {{"q_lin_jerk", &o->q_lin_jerk},
                         {"q_ang_jerk", &o->q_ang_jerk},
                         {"gate_probability", &o->gate_probability},
                         {"nis_probability", &o->nis_probability},
                         {"soft_nis_probability", &o->soft_nis_probability},
                         {"manoeuvre_inflation", &o->manoeuvre_inflation},
                         {"manoeuvre_prior", &o->manoeuvre_prior},
                         {"accel_step_sigma", &o->accel_step_sigma},
                         {"ang_accel_step_sigma", &o->ang_accel_step_sigma},
                         {"max_gap_s", &o->max_gap_s},
                         {"gyro_sigma", &o->gyro_sigma},
                         {"max_position_sigma_m", &o->max_position_sigma_m},
                         {"max_rotation_sigma_rad", &o->max_rotation_sigma_rad},
                         {"lost_fraction", &o->lost_fraction},
                         {"init_position_sigma_m", &o->init_position_sigma_m},
                         {"init_rotation_sigma_rad", &o->init_rotation_sigma_rad},
                         {"init_velocity_sigma", &o->init_velocity_sigma},
                         {"init_rate_sigma", &o->init_rate_sigma},
                         {"init_accel_sigma", &o->init_accel_sigma},
                         {"init_ang_accel_sigma", &o->init_ang_accel_sigma}};
    struct I {
      const char* key;
      int* value;
    };
    const I ints[] = {{"min_ok_hits", &o->min_ok_hits},
                      {"min_track_revolutions", &o->min_track_revolutions},
                      {"manoeuvre_min_gated", &o->manoeuvre_min_gated},
                      {"lost_min_hits", &o->lost_min_hits},
                      {"lost_unexplained_revolutions", &o->lost_unexplained_revolutions},
                      {"iterations", &o->iterations},
                      {"init_iterations", &o->init_iterations}};
    std::set<std::string> allowed;
    for (const auto& d : doubles) allowed.insert(d.key);
    for (const auto& i : ints) allowed.insert(i.key);
    CheckKeys(n, f, allowed);
    for (const auto& kv : n) {
      const std::string k = kv.first.as<std::string>();
      for (const auto& d : doubles)
        if (k == d.key) *d.value = Double(kv.second, f + "." + k);
      for (const auto& i : ints)
        if (k == i.key) *i.value = Int(kv.second, f + "." + k);
      std::string e;
      if (!o->IsValid(&e)) Fail(kv.second, f + "." + k, e);
    }
  }

  // monitoring: survey monitoring (lps/survey_monitor.h); every field checked,
  // the options' own rules (MonitoringOptions::IsValid) name the field.
  void ParseMonitoring(const YAML::Node& m, MonitoringOptions* o) const {
    const std::string f = "monitoring";
    CheckKeys(m, f, {"enabled", "action", "window_s", "block_s", "false_alarm", "min_hits", "outlier_sigma",
                     "max_outlier_fraction", "min_receivers", "attribution_margin", "ambiguous_blocks",
                     "alternative_ratio"});
    if (m["enabled"]) o->enabled = Bool(m["enabled"], f + ".enabled");
    if (m["action"]) {
      const std::string a = String(m["action"], f + ".action");
      if (a == "exclude")
        o->action = MonitoringOptions::Action::kExclude;
      else if (a == "report")
        o->action = MonitoringOptions::Action::kReport;
      else
        Fail(m["action"], f + ".action", "expected exclude or report, got '" + a + "'");
    }
    if (m["window_s"]) o->window_s = Double(m["window_s"], f + ".window_s");
    if (m["block_s"]) o->block_s = Double(m["block_s"], f + ".block_s");
    if (m["false_alarm"]) o->false_alarm = Double(m["false_alarm"], f + ".false_alarm");
    if (m["min_hits"]) o->min_hits = Int(m["min_hits"], f + ".min_hits");
    if (m["outlier_sigma"]) o->outlier_sigma = Double(m["outlier_sigma"], f + ".outlier_sigma");
    if (m["max_outlier_fraction"])
      o->max_outlier_fraction = Double(m["max_outlier_fraction"], f + ".max_outlier_fraction");
    if (m["min_receivers"]) o->min_receivers = Int(m["min_receivers"], f + ".min_receivers");
    if (m["attribution_margin"]) o->attribution_margin = Double(m["attribution_margin"], f + ".attribution_margin");
    if (m["ambiguous_blocks"]) o->ambiguous_blocks = Int(m["ambiguous_blocks"], f + ".ambiguous_blocks");
    if (m["alternative_ratio"]) o->alternative_ratio = Double(m["alternative_ratio"], f + ".alternative_ratio");
    std::string e;
    if (!o->IsValid(&e)) {
      // "field: what": point at that field's line when it was given.
      const std::string key = e.substr(0, e.find(':'));
      Fail(m[key] ? m[key] : m, f + "." + key, e.substr(e.find(':') + 2));
    }
  }

  Config Parse(const YAML::Node& root) const {
    Config cfg;
    cfg.path = file_;
    if (!root.IsDefined() || root.IsNull()) Fail(root, "(top level)", "empty configuration");
    CheckKeys(root, "", {"plugin_dir", "tracking", "residual_flag_factor", "solver_options", "transmitters", "landmarks",
                         "node", "monitoring"});
    if (root["monitoring"]) ParseMonitoring(root["monitoring"], &cfg.monitoring);
    if (root["plugin_dir"]) {
      cfg.plugin_dir = String(root["plugin_dir"], "plugin_dir");
      if (!cfg.plugin_dir.empty() && fs::path(cfg.plugin_dir).is_relative() && !file_.empty() && file_[0] != '<')
        cfg.plugin_dir = (fs::path(file_).parent_path() / cfg.plugin_dir).lexically_normal().string();
    }
    if (root["tracking"]) {
      const YAML::Node t = root["tracking"];
      CheckKeys(t, "tracking", {"max_age_s", "twist_window", "refine_only_when_tracked", "estimator", "tracker"});
      if (t["estimator"]) {
        const std::string e = String(t["estimator"], "tracking.estimator");
        if (e == "tracker")
          cfg.tracking.estimator = TrackingOptions::Estimator::kTracker;
        else if (e == "chain")
          cfg.tracking.estimator = TrackingOptions::Estimator::kChain;
        else
          Fail(t["estimator"], "tracking.estimator", "expected tracker or chain, got '" + e + "'");
      }
      if (t["tracker"]) ParseTracker(t["tracker"], &cfg.tracking.tracker);
      if (t["refine_only_when_tracked"])
        cfg.tracking.refine_only_when_tracked = Bool(t["refine_only_when_tracked"], "tracking.refine_only_when_tracked");
      if (t["max_age_s"]) cfg.tracking.max_age_s = Double(t["max_age_s"], "tracking.max_age_s");
      if (t["twist_window"]) cfg.tracking.twist_window = Int(t["twist_window"], "tracking.twist_window");
      if (cfg.tracking.max_age_s < 0) Fail(t["max_age_s"], "tracking.max_age_s", "must be >= 0");
      if (cfg.tracking.twist_window < 2 || cfg.tracking.twist_window > kMaxTwistWindow)
        Fail(t["twist_window"], "tracking.twist_window", "must be in [2, " + std::to_string(kMaxTwistWindow) + "]");
    }
    if (root["residual_flag_factor"]) {
      cfg.residual_flag_factor = Double(root["residual_flag_factor"], "residual_flag_factor");
      if (!(cfg.residual_flag_factor > 1)) Fail(root["residual_flag_factor"], "residual_flag_factor", "must be > 1");
    }
    std::map<std::string, SolverOptions> defaults;
    if (root["solver_options"]) ParseOptions(root["solver_options"], "solver_options", &defaults);

    const YAML::Node lms = Required(root, "landmarks", "(top level)");
    if (!lms.IsSequence() || lms.size() == 0) Fail(lms, "landmarks", "expected a non-empty list");
    for (size_t i = 0; i < lms.size(); ++i) {
      const std::string f = "landmarks[" + std::to_string(i) + "]";
      const YAML::Node l = lms[i];
      CheckKeys(l, f, {"id", "x", "y", "z", "survey", "sigma_mm"});
      Landmark lm;
      lm.id = Int(Required(l, "id", f), f + ".id");
      const LandmarkSurvey sv = ParseSurvey(l, f);
      if (sv.kind == LandmarkSurvey::Kind::kUnknown) {
        // A new receiver, to be located by lps_calibrate: no coordinates yet;
        // not in the landmark map (the solvers do not use it).
        for (const char* k : {"x", "y", "z"})
          if (l[k]) Fail(l[k], f + "." + k, "a landmark with survey: unknown has no coordinates (give none, or use survey: approximate)");
        if (cfg.landmarks.Find(lm.id) || cfg.landmark_survey.count(lm.id))
          Fail(l["id"], f + ".id", "duplicate landmark id " + std::to_string(lm.id));
        cfg.unsurveyed.push_back(lm.id);
        cfg.landmark_survey[lm.id] = sv;
        continue;
      }
      lm.p = Vec3(Double(Required(l, "x", f), f + ".x"), Double(Required(l, "y", f), f + ".y"),
                  Double(Required(l, "z", f), f + ".z"));
      if (!cfg.landmarks.Add(lm) || cfg.landmark_survey.count(lm.id))
        Fail(l["id"], f + ".id", "duplicate landmark id " + std::to_string(lm.id));
      cfg.landmark_survey[lm.id] = sv;
    }

    const YAML::Node txs = Required(root, "transmitters", "(top level)");
    if (!txs.IsSequence() || txs.size() == 0) Fail(txs, "transmitters", "expected a non-empty list");
    for (size_t i = 0; i < txs.size(); ++i) {
      const std::string f = "transmitters[" + std::to_string(i) + "]";
      TransmitterConfig t = ParseTransmitter(txs[i], f, defaults);
      if (cfg.FindTransmitter(t.calib.id))
        Fail(txs[i]["id"], f + ".id", "duplicate transmitter id " + std::to_string(t.calib.id));
      cfg.transmitters.push_back(std::move(t));
    }
    if (root["node"]) cfg.node = root["node"];
    // What a transmitter's pipeline is built from: its own entry and every
    // section but node: and the other transmitters, re-emitted (comments and
    // layout of the text do not matter; key order does), and the resolved
    // plugin directory.
    YAML::Node rest = YAML::Clone(root);
    rest.remove("node");
    rest.remove("transmitters");
    const std::string common = Canonical(rest) + "\n---\nplugin_dir: " + cfg.plugin_dir + "\n---\n";
    for (size_t i = 0; i < txs.size(); ++i) cfg.transmitters[i].fingerprint = common + Canonical(YAML::Clone(txs[i]));
    return cfg;
  }

};

}  // namespace

Config ParseConfig(const std::string& text, const std::string& name) {
  // Every field is checked before it is converted, so nothing should throw
  // anything but ConfigError; ParseYamlText turns whatever yaml-cpp still
  // throws into one.
  return ParseYamlText(text, name, [&](const YAML::Node& root) { return Parser(name).Parse(root); });
}

Config LoadConfig(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw ConfigError(path + ": cannot open configuration file");
  std::stringstream ss;
  ss << f.rdbuf();
  return ParseConfig(ss.str(), path);
}

std::string ExecutableDir() {
  std::error_code ec;
  fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) return ".";
  return p.parent_path().string();
}

std::string DefaultConfigPath() {
  if (const char* env = std::getenv("LPS_CONFIG"); env && *env) return env;
  std::error_code ec;
  const fs::path installed = fs::path(ExecutableDir()) / ".." / "share" / "lps" / "config" / "lps.yaml";
  if (fs::exists(installed, ec)) return installed.lexically_normal().string();
#ifdef LPS_SOURCE_CONFIG
  return LPS_SOURCE_CONFIG;
#else
  return "config/lps.yaml";
#endif
}

}  // namespace lps
