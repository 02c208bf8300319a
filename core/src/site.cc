#include <lps/site.h>

#include "yaml_fields.h"

#include <Eigen/SVD>

#include <fstream>
#include <iomanip>
#include <set>
#include <sstream>

namespace lps {

bool BodyTrackerOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(q_accel > 0) || !(q_ang_accel > 0)) return fail("q_accel and q_ang_accel must be > 0");
  if (!(gate_probability > 0.5 && gate_probability < 1)) return fail("gate_probability must be in (0.5, 1)");
  if (!(max_gap_s > 0)) return fail("max_gap_s must be > 0");
  if (!(max_position_sigma_m > 0)) return fail("max_position_sigma_m must be > 0");
  if (!(init_window_s > 0)) return fail("init_window_s must be > 0");
  if (!(init_velocity_sigma > 0) || !(init_rate_sigma > 0)) return fail("init_velocity_sigma and init_rate_sigma must be > 0");
  if (iterations < 1 || iterations > 20) return fail("iterations must be in [1, 20]");
  if (min_hits < 1) return fail("min_hits must be >= 1");
  if (lost_revolutions < 1) return fail("lost_revolutions must be >= 1");
  if (!(manoeuvre_position_sigma >= 0) || !(manoeuvre_velocity_sigma >= 0))
    return fail("manoeuvre_position_sigma and manoeuvre_velocity_sigma must be >= 0");
  if (!(hit_time_sigma_s >= 0 && hit_time_sigma_s < 0.1)) return fail("hit_time_sigma_s must be in [0, 0.1)");
  if (!(hit_time_jitter_s >= 0 && hit_time_jitter_s < 0.1)) return fail("hit_time_jitter_s must be in [0, 0.1)");
  if (!(still_window_s >= 0 && still_window_s <= 5)) return fail("still_window_s must be in [0, 5]");
  if (!(still_gyro_rad_s > 0)) return fail("still_gyro_rad_s must be positive");
  if (!(still_acc_m_s2 > 0)) return fail("still_acc_m_s2 must be positive");
  if (!(still_velocity_sigma > 0)) return fail("still_velocity_sigma must be positive");
  if (!(still_acc_q > 0)) return fail("still_acc_q must be positive");
  if (!(position_floor_m >= 0 && position_floor_m < 1)) return fail("position_floor_m must be in [0, 1)");
  return true;
}

namespace {

class SiteParser : public YamlFields {
 public:
  using YamlFields::YamlFields;

  Vec3 Vector(const YAML::Node& n, const std::string& field) const {
    if (!n.IsSequence() || n.size() != 3) Fail(n, field, "expected [x, y, z]");
    return Vec3(Double(n[0], field + "[0]"), Double(n[1], field + "[1]"), Double(n[2], field + "[2]"));
  }

  Mat3 Rotation(const YAML::Node& n, const std::string& field) const {
    if (!n.IsSequence() || n.size() != 3) Fail(n, field, "expected three rows [[r00, r01, r02], ...]");
    Mat3 R;
    for (int i = 0; i < 3; ++i) R.row(i) = Vector(n[i], field + "[" + std::to_string(i) + "]").transpose();
    // Surveyed or logged rotations carry single-precision rounding: accept
    // them within 1e-5 and use the nearest rotation.
    const double e = (R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff();
    if (!(e < 1e-5) || !(R.determinant() > 0)) {
      std::ostringstream os;
      os << "not a rotation: |R^T R - I| = " << e << ", det = " << R.determinant() << " (expected within 1e-5 of orthonormal, det +1)";
      Fail(n, field, os.str());
    }
    Eigen::JacobiSVD<Mat3> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
    return svd.matrixU() * svd.matrixV().transpose();
  }

  lh2::SweepCalibration Sweep(const YAML::Node& n, const std::string& f) const {
    CheckKeys(n, f, {"phase", "tilt", "curve", "gibmag", "gibphase", "ogeemag", "ogeephase"});
    lh2::SweepCalibration c;
    auto get = [&](const char* k, double* v) {
      if (n[k]) *v = Double(n[k], f + "." + k);
    };
    get("phase", &c.phase);
    get("tilt", &c.tilt);
    get("curve", &c.curve);
    get("gibmag", &c.gibmag);
    get("gibphase", &c.gibphase);
    get("ogeemag", &c.ogeemag);
    get("ogeephase", &c.ogeephase);
    if (std::abs(c.tilt) > 0.2) Fail(n["tilt"], f + ".tilt", "must be within +-0.2 rad of the nominal +-30 deg");
    if (std::abs(c.phase) > 0.2) Fail(n["phase"], f + ".phase", "must be within +-0.2 rad");
    if (std::abs(c.gibmag) > 0.05) Fail(n["gibmag"], f + ".gibmag", "must be within +-0.05 rad");
    return c;
  }

  Plane ParsePlane(const YAML::Node& n, const std::string& f) const {
    CheckKeys(n, f, {"a", "b", "c", "d"});
    Plane p;
    p.n = Vec3(Double(Required(n, "a", f), f + ".a"), Double(Required(n, "b", f), f + ".b"),
               Double(Required(n, "c", f), f + ".c"));
    p.d = Double(Required(n, "d", f), f + ".d");
    if (!(std::fabs(p.n.norm() - 1.0) <= 1e-6)) Fail(n, f, "normal (a, b, c) must be a unit vector");
    if (!(std::fabs(p.d) < 1)) Fail(n["d"], f + ".d", "must be below 1 m");
    return p;
  }

  FixedTransmitter Transmitter(const YAML::Node& n, const std::string& f) const {
    CheckKeys(n, f, {"id", "model", "period_s", "sigma_mrad", "origin", "rotation", "position_sigma_mm",
                     "rotation_sigma_mrad", "calibration", "use_factory_terms", "sweep_phase_deg", "angle_model",
                     "planes", "elevation_limits_deg"});
    FixedTransmitter t;
    t.line = n.Mark().line + 1;
    t.id = Int(Required(n, "id", f), f + ".id");
    if (t.id < 0) Fail(n["id"], f + ".id", "must be >= 0");
    const std::string model = n["model"] ? String(n["model"], f + ".model") : std::string("lighthouse2");
    if (model == "wmps") {
      t.model = FixedTransmitter::Model::kWmpsPlanes;
      t.sweep_phase[0] = t.sweep_phase[1] = 0;
      for (const char* k : {"calibration", "use_factory_terms", "angle_model"})
        if (n[k]) Fail(n[k], f + "." + k, "is a lighthouse2 key; a wmps transmitter has planes");
      const YAML::Node pl = Required(n, "planes", f);
      if (!pl.IsSequence() || pl.size() != 2) Fail(pl, f + ".planes", "expected a list of two planes {a, b, c, d}");
      for (int m = 0; m < 2; ++m) t.planes[m] = ParsePlane(pl[m], f + ".planes[" + std::to_string(m) + "]");
      if (n["elevation_limits_deg"]) {
        const YAML::Node e = n["elevation_limits_deg"];
        const std::string fe = f + ".elevation_limits_deg";
        if (!e.IsSequence() || e.size() != 2) Fail(e, fe, "expected [min, max] in degrees");
        t.elevation_min = kDeg * Double(e[0], fe + "[0]");
        t.elevation_max = kDeg * Double(e[1], fe + "[1]");
        if (!(t.elevation_min < t.elevation_max && t.elevation_min >= -90 * kDeg && t.elevation_max <= 90 * kDeg))
          Fail(e, fe, "must be increasing, within [-90, 90]");
      }
    } else if (model == "lighthouse2") {
      for (const char* k : {"planes", "elevation_limits_deg"})
        if (n[k]) Fail(n[k], f + "." + k, "is a wmps key; a lighthouse2 station has its calibration terms");
    } else {
      Fail(n["model"], f + ".model", "expected lighthouse2 or wmps, got '" + model + "'");
    }
    if (n["period_s"]) t.period_s = Double(n["period_s"], f + ".period_s");
    if (!(t.period_s > 1e-3 && t.period_s < 1)) Fail(n["period_s"], f + ".period_s", "must be in (0.001, 1) s");
    if (n["sigma_mrad"]) t.sigma_rad = 1e-3 * Double(n["sigma_mrad"], f + ".sigma_mrad");
    if (!(t.sigma_rad > 0)) Fail(n["sigma_mrad"], f + ".sigma_mrad", "must be > 0");
    t.pose.T = Vector(Required(n, "origin", f), f + ".origin");
    t.pose.C = Rotation(Required(n, "rotation", f), f + ".rotation");
    if (n["position_sigma_mm"]) t.position_sigma_m = 1e-3 * Double(n["position_sigma_mm"], f + ".position_sigma_mm");
    if (n["rotation_sigma_mrad"]) t.rotation_sigma_rad = 1e-3 * Double(n["rotation_sigma_mrad"], f + ".rotation_sigma_mrad");
    if (t.position_sigma_m < 0 || t.rotation_sigma_rad < 0) Fail(n, f, "sigmas must be >= 0");
    if (n["use_factory_terms"]) t.use_factory_terms = Bool(n["use_factory_terms"], f + ".use_factory_terms");
    if (n["angle_model"]) {
      const std::string m = String(n["angle_model"], f + ".angle_model");
      if (m == "firmware")
        t.angle_model = lh2::Model::kFirmware;
      else if (m == "full")
        t.angle_model = lh2::Model::kFull;
      else
        Fail(n["angle_model"], f + ".angle_model", "expected firmware or full, got '" + m + "'");
    }
    if (n["calibration"]) {
      const YAML::Node c = n["calibration"];
      if (!c.IsSequence() || c.size() != 2) Fail(c, f + ".calibration", "expected a list of two sweeps");
      for (int m = 0; m < 2; ++m) t.lh2.sweep[m] = Sweep(c[m], f + ".calibration[" + std::to_string(m) + "]");
    }
    if (n["sweep_phase_deg"]) {
      const YAML::Node s = n["sweep_phase_deg"];
      if (!s.IsSequence() || s.size() != 2) Fail(s, f + ".sweep_phase_deg", "expected [sweep 0, sweep 1] in degrees");
      for (int m = 0; m < 2; ++m) {
        t.sweep_phase[m] = kDeg * Double(s[m], f + ".sweep_phase_deg[" + std::to_string(m) + "]");
        if (!(t.sweep_phase[m] >= 0 && t.sweep_phase[m] < kTwoPi)) Fail(s[m], f + ".sweep_phase_deg", "must be in [0, 360)");
      }
    }
    return t;
  }

  Body ParseBody(const YAML::Node& n, const std::string& f) const {
    CheckKeys(n, f, {"id", "name", "sensors", "imu"});
    Body b;
    b.line = n.Mark().line + 1;
    b.id = Int(Required(n, "id", f), f + ".id");
    if (b.id < 0) Fail(n["id"], f + ".id", "must be >= 0");
    if (n["name"]) b.name = String(n["name"], f + ".name");
    const YAML::Node s = Required(n, "sensors", f);
    if (!s.IsSequence() || s.size() < 3) Fail(s, f + ".sensors", "expected a list of at least 3 sensor positions [x, y, z] (m)");
    if (s.size() > 64) Fail(s, f + ".sensors", "at most 64 sensors");
    for (size_t i = 0; i < s.size(); ++i) b.sensors.push_back(Vector(s[i], f + ".sensors[" + std::to_string(i) + "]"));
    double span = 0;
    for (const auto& a : b.sensors)
      for (const auto& c : b.sensors) span = std::max(span, (a - c).norm());
    if (!(span > 1e-3)) Fail(s, f + ".sensors", "the sensors must span more than 1 mm");
    if (n["imu"]) {
      const YAML::Node m = n["imu"];
      CheckKeys(m, f + ".imu", {"rotation", "gyro_sigma_rad_s", "use_accelerometer", "acc_q", "acc_bias_sigma", "acc_bias_walk"});
      if (m["use_accelerometer"]) b.imu.use_accelerometer = Bool(m["use_accelerometer"], f + ".imu.use_accelerometer");
      for (const auto& [key, dst] : {std::pair<const char*, double*>{"acc_q", &b.imu.acc_q},
                                     {"acc_bias_sigma", &b.imu.acc_bias_sigma},
                                     {"acc_bias_walk", &b.imu.acc_bias_walk}}) {
        if (!m[key]) continue;
        *dst = Double(m[key], f + ".imu." + key);
        if (!(*dst > 0)) Fail(m[key], f + ".imu." + key, "must be > 0");
      }
      b.imu.present = true;
      if (m["rotation"]) b.imu.R_body_imu = Rotation(m["rotation"], f + ".imu.rotation");
      if (m["gyro_sigma_rad_s"]) b.imu.gyro_sigma_rad_s = Double(m["gyro_sigma_rad_s"], f + ".imu.gyro_sigma_rad_s");
      if (!(b.imu.gyro_sigma_rad_s > 0)) Fail(m["gyro_sigma_rad_s"], f + ".imu.gyro_sigma_rad_s", "must be > 0");
    }
    return b;
  }

  void Tracker(const YAML::Node& n, BodyTrackerOptions* o) const {
    struct Field {
      const char* key;
      double BodyTrackerOptions::*d;
      int BodyTrackerOptions::*i;
    };
    static const Field kFields[] = {
        {"q_accel", &BodyTrackerOptions::q_accel, nullptr},
        {"q_ang_accel", &BodyTrackerOptions::q_ang_accel, nullptr},
        {"gate_probability", &BodyTrackerOptions::gate_probability, nullptr},
        {"max_gap_s", &BodyTrackerOptions::max_gap_s, nullptr},
        {"max_position_sigma_m", &BodyTrackerOptions::max_position_sigma_m, nullptr},
        {"init_window_s", &BodyTrackerOptions::init_window_s, nullptr},
        {"init_velocity_sigma", &BodyTrackerOptions::init_velocity_sigma, nullptr},
        {"init_rate_sigma", &BodyTrackerOptions::init_rate_sigma, nullptr},
        {"manoeuvre_position_sigma", &BodyTrackerOptions::manoeuvre_position_sigma, nullptr},
        {"hit_time_sigma_s", &BodyTrackerOptions::hit_time_sigma_s, nullptr},
        {"hit_time_jitter_s", &BodyTrackerOptions::hit_time_jitter_s, nullptr},
        {"still_window_s", &BodyTrackerOptions::still_window_s, nullptr},
        {"still_gyro_rad_s", &BodyTrackerOptions::still_gyro_rad_s, nullptr},
        {"still_acc_m_s2", &BodyTrackerOptions::still_acc_m_s2, nullptr},
        {"still_velocity_sigma", &BodyTrackerOptions::still_velocity_sigma, nullptr},
        {"still_acc_q", &BodyTrackerOptions::still_acc_q, nullptr},
        {"position_floor_m", &BodyTrackerOptions::position_floor_m, nullptr},
        {"manoeuvre_velocity_sigma", &BodyTrackerOptions::manoeuvre_velocity_sigma, nullptr},
        {"iterations", nullptr, &BodyTrackerOptions::iterations},
        {"min_hits", nullptr, &BodyTrackerOptions::min_hits},
        {"lost_revolutions", nullptr, &BodyTrackerOptions::lost_revolutions},
    };
    std::set<std::string> allowed;
    for (const auto& k : kFields) allowed.insert(k.key);
    CheckKeys(n, "tracker", allowed);
    for (const auto& k : kFields) {
      if (!n[k.key]) continue;
      const std::string f = std::string("tracker.") + k.key;
      if (k.d)
        o->*k.d = Double(n[k.key], f);
      else
        o->*k.i = Int(n[k.key], f);
    }
    std::string why;
    if (!o->IsValid(&why)) Fail(n, "tracker", why);
  }

  SiteConfig Parse(const YAML::Node& root) const {
    SiteConfig site;
    site.path = file_;
    if (!root.IsDefined() || root.IsNull()) Fail(root, "(top level)", "empty configuration");
    // `node:` is the DDS node's section (lps_node/node_options.h), read by the node, not here.
    CheckKeys(root, "", {"geometry", "fixed_transmitters", "bodies", "tracker", "log_latency_s", "node"});
    const std::string g = String(Required(root, "geometry", "(top level)"), "geometry");
    if (g != "fixed_transmitters") Fail(root["geometry"], "geometry", "expected fixed_transmitters, got '" + g + "'");
    if (root["log_latency_s"]) site.log_latency_s = Double(root["log_latency_s"], "log_latency_s");
    const YAML::Node txs = Required(root, "fixed_transmitters", "(top level)");
    if (!txs.IsSequence() || txs.size() == 0) Fail(txs, "fixed_transmitters", "expected a non-empty list");
    for (size_t i = 0; i < txs.size(); ++i) {
      const std::string f = "fixed_transmitters[" + std::to_string(i) + "]";
      FixedTransmitter t = Transmitter(txs[i], f);
      if (site.FindTransmitter(t.id)) Fail(txs[i]["id"], f + ".id", "duplicate transmitter id " + std::to_string(t.id));
      site.transmitters.push_back(t);
    }
    const YAML::Node bodies = Required(root, "bodies", "(top level)");
    if (!bodies.IsSequence() || bodies.size() == 0) Fail(bodies, "bodies", "expected a non-empty list");
    for (size_t i = 0; i < bodies.size(); ++i) {
      const std::string f = "bodies[" + std::to_string(i) + "]";
      Body b = ParseBody(bodies[i], f);
      if (site.FindBody(b.id)) Fail(bodies[i]["id"], f + ".id", "duplicate body id " + std::to_string(b.id));
      site.bodies.push_back(b);
    }
    if (root["tracker"]) Tracker(root["tracker"], &site.tracker);
    return site;
  }
};

}  // namespace

bool IsSiteConfigText(const std::string& text) {
  try {
    const YAML::Node root = YAML::Load(text);
    return root.IsMap() && root["geometry"] && root["geometry"].IsScalar() &&
           root["geometry"].Scalar() == "fixed_transmitters";
  } catch (const YAML::Exception&) {
    return false;
  }
}

bool IsSiteConfigFile(const std::string& path) {
  std::ifstream f(path);
  if (!f) return false;
  std::stringstream ss;
  ss << f.rdbuf();
  return IsSiteConfigText(ss.str());
}

SiteConfig ParseSite(const std::string& text, const std::string& name) {
  return ParseYamlText(text, name, [&](const YAML::Node& root) { return SiteParser(name).Parse(root); });
}

SiteConfig LoadSite(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw ConfigError(path + ": cannot open configuration file");
  std::stringstream ss;
  ss << f.rdbuf();
  return ParseSite(ss.str(), path);
}

std::string SiteToYaml(const SiteConfig& s) {
  std::ostringstream os;
  os << std::setprecision(17);
  os << "geometry: fixed_transmitters\n";
  os << "log_latency_s: " << s.log_latency_s << "\n";
  os << "fixed_transmitters:\n";
  for (const auto& t : s.transmitters) {
    const bool wmps = t.model == FixedTransmitter::Model::kWmpsPlanes;
    os << "  - id: " << t.id << "\n    model: " << (wmps ? "wmps" : "lighthouse2") << "\n";
    os << "    period_s: " << t.period_s << "\n    sigma_mrad: " << 1e3 * t.sigma_rad << "\n";
    os << "    origin: [" << t.pose.T.x() << ", " << t.pose.T.y() << ", " << t.pose.T.z() << "]\n";
    os << "    rotation:\n";
    for (int i = 0; i < 3; ++i)
      os << "      - [" << t.pose.C(i, 0) << ", " << t.pose.C(i, 1) << ", " << t.pose.C(i, 2) << "]\n";
    if (t.position_sigma_m > 0) os << "    position_sigma_mm: " << 1e3 * t.position_sigma_m << "\n";
    if (t.rotation_sigma_rad > 0) os << "    rotation_sigma_mrad: " << 1e3 * t.rotation_sigma_rad << "\n";
    os << "    sweep_phase_deg: [" << t.sweep_phase[0] / kDeg << ", " << t.sweep_phase[1] / kDeg << "]\n";
    if (wmps) {
      os << "    planes:\n";
      for (const auto& p : t.planes)
        os << "      - {a: " << p.n.x() << ", b: " << p.n.y() << ", c: " << p.n.z() << ", d: " << p.d << "}\n";
      os << "    elevation_limits_deg: [" << t.elevation_min / kDeg << ", " << t.elevation_max / kDeg << "]\n";
      continue;
    }
    os << "    use_factory_terms: " << (t.use_factory_terms ? "true" : "false") << "\n";
    os << "    angle_model: " << (t.angle_model == lh2::Model::kFull ? "full" : "firmware") << "\n";
    os << "    calibration:\n";
    for (const auto& c : t.lh2.sweep)
      os << "      - {phase: " << c.phase << ", tilt: " << c.tilt << ", curve: " << c.curve << ", gibmag: " << c.gibmag
         << ", gibphase: " << c.gibphase << ", ogeemag: " << c.ogeemag << ", ogeephase: " << c.ogeephase << "}\n";
  }
  os << "bodies:\n";
  for (const auto& b : s.bodies) {
    os << "  - id: " << b.id << "\n";
    if (!b.name.empty()) os << "    name: " << b.name << "\n";
    os << "    sensors:\n";
    for (const auto& p : b.sensors) os << "      - [" << p.x() << ", " << p.y() << ", " << p.z() << "]\n";
    if (b.imu.present) {
      os << "    imu:\n      gyro_sigma_rad_s: " << b.imu.gyro_sigma_rad_s
         << "\n      use_accelerometer: " << (b.imu.use_accelerometer ? "true" : "false") << "\n      acc_q: " << b.imu.acc_q
         << "\n      acc_bias_sigma: " << b.imu.acc_bias_sigma << "\n      acc_bias_walk: " << b.imu.acc_bias_walk
         << "\n      rotation:\n";
      for (int i = 0; i < 3; ++i)
        os << "        - [" << b.imu.R_body_imu(i, 0) << ", " << b.imu.R_body_imu(i, 1) << ", " << b.imu.R_body_imu(i, 2)
           << "]\n";
    }
  }
  const BodyTrackerOptions& o = s.tracker;
  os << "tracker:\n  q_accel: " << o.q_accel << "\n  q_ang_accel: " << o.q_ang_accel
     << "\n  gate_probability: " << o.gate_probability << "\n  max_gap_s: " << o.max_gap_s
     << "\n  max_position_sigma_m: " << o.max_position_sigma_m << "\n  init_window_s: " << o.init_window_s
     << "\n  init_velocity_sigma: " << o.init_velocity_sigma << "\n  init_rate_sigma: " << o.init_rate_sigma
     << "\n  iterations: " << o.iterations << "\n  min_hits: " << o.min_hits
     << "\n  lost_revolutions: " << o.lost_revolutions << "\n  manoeuvre_position_sigma: " << o.manoeuvre_position_sigma
     << "\n  manoeuvre_velocity_sigma: " << o.manoeuvre_velocity_sigma << "\n  hit_time_sigma_s: " << o.hit_time_sigma_s
     << "\n  hit_time_jitter_s: " << o.hit_time_jitter_s << "\n  still_window_s: " << o.still_window_s
     << "\n  still_gyro_rad_s: " << o.still_gyro_rad_s << "\n  still_acc_m_s2: " << o.still_acc_m_s2
     << "\n  still_velocity_sigma: " << o.still_velocity_sigma << "\n  still_acc_q: " << o.still_acc_q
     << "\n  position_floor_m: " << o.position_floor_m
     << "\n";
  return os.str();
}

}  // namespace lps
