// lps_calib_bench: the numbers of bench/calibration/REPORT.md. Simulates calibration recordings of the reference layout
// (config/lps.yaml, landmarks 1, 3, 6 held) and of a 12-receiver room layout
// (4 held) with lps::Simulator, starts from a perturbed configuration
// (landmarks up to 20 mm, normals 0.05 deg, d2 0.5 mm), calibrates with
// lps::calib::Calibrate and prints Markdown tables: landmark errors before
// and after with sigma, plane errors, NEES over seeds, time, and the pose
// error of the chain with the true, perturbed and calibrated configurations.
// --write-dir also writes a recording and its starting configuration for
// lps_calibrate (the tool's timing).
#include "room_layout.h"

#include <lps/calibration_ba.h>
#include <lps/config.h>
#include <lps/pipeline.h>
#include <lps/plugin_host.h>
#include <lps/simulator.h>

#include <CLI/CLI.hpp>
#include <yaml-cpp/yaml.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

namespace {

using namespace lps;

double NormalAngle(const Plane& a, const Plane& b) { return std::atan2(a.n.cross(b.n).norm(), a.n.dot(b.n)); }

// 12 receivers on the walls of the 8 m x 6 m x 2.5 m room, facing the volume.
Config RoomConfig(const Config& ref) {
  Config c = ref;
  bench::SetRoomLayout(&c);
  return c;
}

struct Case {
  std::string name;
  const Config* truth;
  std::vector<int> held;
  calib::SimRecordingOptions sim;
  calib::RecordingOptions::Motion motion;
};

struct Outcome {
  calib::CalibrationResult res;
  Config start;
  double prepare_s = 0;
  int revolutions = 0;
};

int g_twist_window = 0, g_twist_refits = -1, g_twist_degree = 0;  // --twist-window, --twist-refits (0 / -1: the library's defaults)

Outcome RunCase(const Case& c, uint64_t seed, const PluginHost& host, bool planes, int max_iterations = 100) {
  Outcome o;
  calib::SimRecordingOptions so = c.sim;
  so.seed = seed;
  const auto revs = calib::SimulateRecording(c.truth->transmitters[0].calib, c.truth->landmarks, so);
  calib::Perturbation p;
  p.seed = seed;
  o.start = calib::PerturbedConfig(*c.truth, c.held, p);
  calib::RecordingOptions ro;
  ro.motion = c.motion;
  calib::CalibrationInput in;
  calib::RecordingSummary rs;
  std::string err;
  const auto t0 = std::chrono::steady_clock::now();
  if (!calib::PrepareRecording(revs, o.start, host, ro, c.name, &in, &rs, &err)) {
    std::fprintf(stderr, "error: %s\n", err.c_str());
    std::exit(1);
  }
  o.prepare_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  o.revolutions = static_cast<int>(in.revolutions.size());
  calib::CalibrationOptions co;
  co.estimate_planes = planes;
  co.max_iterations = max_iterations;
  if (g_twist_window > 0) co.twist_window = g_twist_window;
  if (g_twist_refits >= 0) co.twist_refits = g_twist_refits;
  if (g_twist_degree > 0) co.twist_degree = g_twist_degree;
  if (std::getenv("LPS_CALIB_BENCH_VERBOSE")) co.progress = [](const std::string& m) { std::fprintf(stderr, "%s\n", m.c_str()); };
  o.res = calib::Calibrate(in, co);
  if (o.res.status != calib::CalibrationStatus::kOk)
    std::fprintf(stderr, "%s seed %llu: %s: %s\n", c.name.c_str(), static_cast<unsigned long long>(seed),
                 calib::ToString(o.res.status), o.res.message.c_str());
  return o;
}

// Position RMS error (mm) of the chain on static random poses simulated with
// the truth, solved with configuration `cfg`'s landmarks and planes.
double PoseRmse(const Config& truth, const Config& cfg, const PluginHost& host, uint64_t seed, int n) {
  SimOptions so;
  so.seed = seed;
  so.freeze_pose = true;
  so.revolution_spacing_s = 10;
  Simulator sim(truth.transmitters[0].calib, truth.landmarks, so);
  std::mt19937_64 rng(seed + 5);
  std::vector<Pose> poses;
  for (int i = 0; i < n; ++i) poses.push_back(RandomPose(rng));
  const auto revs = sim.RunPoses(poses);
  Config c = cfg;
  c.tracking.estimator = TrackingOptions::Estimator::kChain;
  c.monitoring.enabled = false;  // poses with the configuration as given (perturbed, calibrated or true)
  std::string err;
  auto pipe = Pipeline::Create(host, c.transmitters[0], c, &err);
  if (!pipe) {
    std::fprintf(stderr, "error: %s\n", err.c_str());
    std::exit(1);
  }
  double ss = 0;
  int k = 0;
  for (const auto& r : revs) {
    std::vector<Observation> obs;
    for (const auto& h : r.hits) {
      Observation o;
      o.receiver_id = h.receiver_id;
      o.landmark = c.landmarks.Find(h.receiver_id)->p;
      std::string e;
      if (!TimingToAngles(h, c.transmitters[0].calib.omega, &o.theta[0], &o.theta[1], &e)) continue;
      obs.push_back(o);
    }
    SolveResult res;
    std::string st;
    pipe->ResetTracking();
    pipe->Solve(obs.data(), static_cast<int>(obs.size()), c.transmitters[0].calib.omega, 0, &res, &st);
    if (!HasPose(res.status)) continue;
    ss += (res.pose.T - r.truth.T).squaredNorm();
    ++k;
  }
  return k ? 1e3 * std::sqrt(ss / k) : NAN;
}

Config Calibrated(const Config& start, const calib::CalibrationResult& r) {
  Config c = start;
  LandmarkMap m;
  for (const auto& l : start.landmarks.all()) {
    Landmark x = l;
    if (const auto* e = r.Find(l.id)) x.p = e->estimate;
    m.Add(x);
  }
  c.landmarks = m;
  for (int k = 0; k < 2; ++k)
    if (r.planes[k].estimated) c.transmitters[0].calib.planes[k] = r.planes[k].estimate;
  return c;
}

bool WriteRecording(const std::string& dir, const Config& truth, const Config& start, const std::string& ref_yaml,
                    const calib::SimRecordingOptions& so) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  const auto revs = calib::SimulateRecording(truth.transmitters[0].calib, truth.landmarks, so);
  std::ofstream t(dir + "/recording.csv");
  if (!t) {
    std::fprintf(stderr, "error: --write-dir %s: cannot write recording.csv there%s%s\n", dir.c_str(), ec ? ": " : "",
                 ec ? ec.message().c_str() : "");
    return false;
  }
  t << "transmitter_id,sweep,receiver_id,t0_ns,t1_ns,t2_ns\n";
  for (const auto& r : revs)
    for (const auto& h : r.hits)
      t << r.transmitter_id << "," << r.sweep << "," << h.receiver_id << "," << h.t0 << "," << h.t1 << "," << h.t2 << "\n";
  YAML::Node root = YAML::Load(ref_yaml);
  for (size_t i = 0; i < root["landmarks"].size(); ++i) {
    YAML::Node l = root["landmarks"][i];
    const int id = l["id"].as<int>();
    const Vec3 p = start.landmarks.Find(id)->p;
    char b[3][32];
    for (int k = 0; k < 3; ++k) std::snprintf(b[k], sizeof b[k], "%.7f", p[k]);
    l["x"] = b[0];
    l["y"] = b[1];
    l["z"] = b[2];
    if (start.landmark_survey.at(id).kind == LandmarkSurvey::Kind::kApproximate) l["survey"] = "approximate";
  }
  for (int m = 0; m < 2; ++m) {
    YAML::Node pl = root["transmitters"][0]["planes"][m];
    const Plane& p = start.transmitters[0].calib.planes[m];
    char b[4][32];
    for (int k = 0; k < 3; ++k) std::snprintf(b[k], sizeof b[k], "%.10f", p.n[k]);
    std::snprintf(b[3], sizeof b[3], "%.9f", p.d);
    pl["a"] = b[0];
    pl["b"] = b[1];
    pl["c"] = b[2];
    pl["d"] = b[3];
  }
  YAML::Emitter em;
  em << root;
  std::ofstream c(dir + "/start.yaml");
  c << em.c_str() << "\n";
  t.close();
  c.close();
  if (!t || !c) {
    std::fprintf(stderr, "error: --write-dir %s: writing recording.csv or start.yaml failed\n", dir.c_str());
    return false;
  }
  std::printf("wrote %s/recording.csv (%zu revolutions) and %s/start.yaml\n", dir.c_str(), revs.size(), dir.c_str());
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"lps_calib_bench: calibration accuracy, sigma honesty and time (bench/calibration/REPORT.md)"};
  std::string config = LPS_SOURCE_CONFIG, plugin_dir, write_dir;
  int seeds = 5, drive = 3600, big = 10000, first_seed = 1, max_iterations = 100;
  bool room_layout = false;
  app.add_option("--config", config, "reference configuration");
  app.add_option("--plugin-dir", plugin_dir, "plugin directory");
  app.add_option("--seeds", seeds, "seeds per case")->check(CLI::PositiveNumber);
  app.add_option("--first-seed", first_seed, "first seed")->check(CLI::PositiveNumber);
  app.add_option("--max-iterations", max_iterations, "Ceres iterations of the last pass")->check(CLI::PositiveNumber);
  app.add_option("--revolutions", drive, "revolutions of the drive")->check(CLI::PositiveNumber);
  app.add_option("--big", big, "revolutions of the timing run (0: none)");
  app.add_option("--write-dir", write_dir, "write a drive recording of --big revolutions and its start configuration");
  app.add_flag("--room", room_layout, "also the 12-receiver room layout (4 held)");
  std::string csv_path;
  app.add_option("--twist-window", g_twist_window, "CalibrationOptions::twist_window (moving: neighbours either side in each motion fit)");
  app.add_option("--twist-refits", g_twist_refits, "CalibrationOptions::twist_refits (moving: motion refits)");
  app.add_option("--twist-degree", g_twist_degree, "CalibrationOptions::twist_degree (2 quadratic, 3 cubic)")->check(CLI::Range(2, 3));
  app.add_option("--csv", csv_path, "write the first seed's per-landmark errors and sigma of every case (for lps_calib_plot)");
  calib::SimRecordingOptions::DriveShape shape;
  double tilt_deg = 30;  // the calibration drive (REPORT.md); an AGV: 6
  bool skip_stations = false;
  app.add_option("--drive-tilt", tilt_deg, "pitch and roll amplitude of the drive, degrees (an AGV: 6)")->check(CLI::Range(0.0, 40.0));
  app.add_option("--drive-pitch-period", shape.pitch_period_s, "s")->check(CLI::PositiveNumber);
  app.add_option("--drive-roll-period", shape.roll_period_s, "s")->check(CLI::PositiveNumber);
  app.add_option("--drive-yaw-period", shape.yaw_period_s, "s, one turn about the spin axis")->check(CLI::PositiveNumber);
  app.add_flag("--skip-stations", skip_stations, "leave out the stations case");
  CLI11_PARSE(app, argc, argv);
  shape.tilt = tilt_deg * kDeg;
  const Config ref = LoadConfig(config);
  std::string ref_yaml;
  {
    std::ifstream f(config);
    std::stringstream ss;
    ss << f.rdbuf();
    ref_yaml = ss.str();
  }
  PluginHost host;
  std::string err;
  if (!host.LoadDirectory(plugin_dir.empty() ? PluginHost::DefaultPluginDir() : plugin_dir, &err) && host.Available().empty()) {
    std::fprintf(stderr, "error: %s\n", err.c_str());
    return 1;
  }
  if (!write_dir.empty()) {
    calib::SimRecordingOptions so;
    so.path = calib::SimRecordingOptions::Path::kDrive;
    so.revolutions = big;
    so.drive = shape;
    so.seed = 1;
    calib::Perturbation p;
    return WriteRecording(write_dir, ref, calib::PerturbedConfig(ref, {1, 3, 6}, p), ref_yaml, so) ? 0 : 1;
  }
  const Config room = RoomConfig(ref);
  std::vector<Case> cases;
  {
    Case c{"reference, drive", &ref, {1, 3, 6}, {}, calib::RecordingOptions::Motion::kMoving};
    c.sim.path = calib::SimRecordingOptions::Path::kDrive;
    c.sim.revolutions = drive;
    c.sim.drive = shape;
    cases.push_back(c);
    Case s{"reference, 100 stations x 10", &ref, {1, 3, 6}, {}, calib::RecordingOptions::Motion::kStations};
    s.sim.stations = 100;
    s.sim.revolutions_per_station = 10;
    if (!skip_stations) cases.push_back(s);
    if (room_layout) {
      Case r{"room 12, drive", &room, {1, 5, 8, 11}, {}, calib::RecordingOptions::Motion::kMoving};
      r.sim.path = calib::SimRecordingOptions::Path::kDrive;
      r.sim.revolutions = drive;
      r.sim.drive = shape;
      cases.push_back(r);
    }
  }
  std::ofstream csv;
  if (!csv_path.empty()) {
    csv.open(csv_path);
    if (!csv) {
      std::fprintf(stderr, "error: --csv %s: cannot write\n", csv_path.c_str());
      return 1;
    }
    csv << "case,landmark,before_mm,after_mm,sigma_mm\n";
  }
  for (const auto& c : cases) {
    std::printf("\n### %s (%d seeds; planes estimated; held: ", c.name.c_str(), seeds);
    for (size_t i = 0; i < c.held.size(); ++i) std::printf("%s%d", i ? ", " : "", c.held[i]);
    std::printf(")\n\n");
    std::printf("| seed | revolutions | landmark RMS start mm | landmark RMS mm | max 5-sigma ratio | normal 1 err arcsec | "
                "normal 2 err arcsec | sigma normal arcsec | d2 err mm | sigma d2 mm | chi2/dof | prepare s | calibrate s |\n");
    std::printf("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n");
    double nees = 0;
    int nn = 0;
    std::vector<std::array<double, 4>> per_lm;  // id, before, after, sigma (first seed)
    Outcome first;
    for (int s = first_seed; s < first_seed + seeds; ++s) {
      Outcome o = RunCase(c, static_cast<uint64_t>(s), host, true, max_iterations);
      if (o.res.status != calib::CalibrationStatus::kOk) continue;
      double ss = 0, ss0 = 0, worst = 0;
      int k = 0;
      for (const auto& e : o.res.landmarks) {
        if (e.role == calib::LandmarkEstimate::Role::kFixed) continue;
        const Vec3 t = c.truth->landmarks.Find(e.id)->p;
        const Vec3 d = e.estimate - t;
        ss += d.squaredNorm();
        ss0 += (e.start - t).squaredNorm();
        nees += d.dot(e.cov.ldlt().solve(d));
        ++nn;
        ++k;
        for (int a = 0; a < 3; ++a) worst = std::max(worst, std::fabs(d[a]) / (5 * std::sqrt(e.cov(a, a))));
        if (s == first_seed) per_lm.push_back({double(e.id), 1e3 * (e.start - t).norm(), 1e3 * d.norm(), 1e3 * std::sqrt(e.cov.trace())});
      }
      const auto& tp = c.truth->transmitters[0].calib.planes;
      std::printf("| %d | %d | %.2f | %.4f | %.2f | %.2f | %.2f | %.2f | %.4f | %.4f | %.3f | %.2f | %.2f |\n", s,
                  o.revolutions, 1e3 * std::sqrt(ss0 / k), 1e3 * std::sqrt(ss / k), worst,
                  NormalAngle(tp[0], o.res.planes[0].estimate) / kArcsec, NormalAngle(tp[1], o.res.planes[1].estimate) / kArcsec,
                  o.res.planes[1].sigma_normal / kArcsec, 1e3 * std::fabs(tp[1].d - o.res.planes[1].estimate.d),
                  1e3 * o.res.planes[1].sigma_d, o.res.chi2_per_dof, o.prepare_s, o.res.total_seconds);
      if (s == first_seed) first = o;
      std::fflush(stdout);
    }
    std::printf("\nLandmark NEES (3 dof) averaged over %d estimates: **%.2f** (ideal 3; the issue asks within 30 %%).\n\n",
                nn, nn ? nees / nn : 0.0);
    std::printf("Seed 1, per landmark: error before -> after (sqrt of the covariance trace):\n\n| id | before mm | after mm | sigma mm |\n| ---: | ---: | ---: | ---: |\n");
    for (const auto& l : per_lm) {
      std::printf("| %d | %.2f | %.4f | %.4f |\n", int(l[0]), l[1], l[2], l[3]);
      if (csv) csv << c.name << ',' << int(l[0]) << ',' << l[1] << ',' << l[2] << ',' << l[3] << '\n';
    }
    if (first.res.status == calib::CalibrationStatus::kOk) {
      const Config cal = Calibrated(first.start, first.res);
      const double e_true = PoseRmse(*c.truth, *c.truth, host, 77, 300);
      const double e_start = PoseRmse(*c.truth, first.start, host, 77, 300);
      const double e_cal = PoseRmse(*c.truth, cal, host, 77, 300);
      std::printf("\nPose error of the chain (closed_form_3pt > ml_refine), 300 static random poses, position RMSE: "
                  "true configuration %.3f mm, perturbed (start) %.3f mm, calibrated %.3f mm (ratio calibrated / true %.3f).\n",
                  e_true, e_start, e_cal, e_cal / e_true);
    }
    std::fflush(stdout);
  }
  if (big > 0) {
    Case c{"reference, drive (timing)", &ref, {1, 3, 6}, {}, calib::RecordingOptions::Motion::kMoving};
    c.sim.path = calib::SimRecordingOptions::Path::kDrive;
    c.sim.revolutions = big;
    c.sim.drive = shape;
    const Outcome o = RunCase(c, 1, host, true);
    std::printf("\n### Time, %d revolutions of the drive, planes estimated (1 thread)\n\n", o.revolutions);
    std::printf("starting poses (chain) %.2f s; calibration %.2f s (adjustment %.2f s, %d iterations in all passes, "
                "covariance %.2f s); status %s\n",
                o.prepare_s, o.res.total_seconds, o.res.solve_seconds, o.res.iterations, o.res.covariance_seconds,
                calib::ToString(o.res.status));
  }
  return 0;
}
