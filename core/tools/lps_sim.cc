// lps_sim: writes a timing CSV (and a truth CSV) from a configuration, a pose
// list or a trajectory, noise sigma and seed.
#include "tool_util.h"

#include <lps/csv.h>
#include <lps/motion_scenarios.h>
#include <lps/simulator.h>

#include <CLI/CLI.hpp>

#include <fstream>
#include <iostream>

int main(int argc, char** argv) {
  CLI::App app{"lps_sim: simulate receiver-hub timings (docs/model.md)"};
  std::string config, poses_path, timing_path, truth_path, trajectory = "circle";
  int tx_id = -1, revolutions = 300;
  double sigma_arcsec = -1, dropout = 0, speed = 0.2, spacing = 0;
  uint64_t seed = 1;
  bool freeze = false, list_scenarios = false;
  std::string scenario_name, gyro_path;
  lps::GyroSimOptions gyro;
  app.add_option("--config", config, "configuration YAML (default: the reference configuration)");
  app.add_option("--transmitter", tx_id, "transmitter id (default: the first in the configuration)");
  app.add_option("--scenario", scenario_name,
                 "a motion scenario of the tracking evaluation (see --list-scenarios): its trajectory, duration, noise, dropout, "
                 "outliers, seed and gaps; --sigma-arcsec, --dropout, --seed, --freeze and -n override them when given");
  app.add_flag("--list-scenarios", list_scenarios, "print the motion scenarios and exit");
  app.add_option("--poses", poses_path, "truth-format CSV of poses, one revolution each (overrides --trajectory)");
  app.add_option("--trajectory", trajectory, "circle (moving, CircleWeave) or random (independent static poses)")
      ->check(CLI::IsMember({"circle", "random"}));
  app.add_option("--revolutions,-n", revolutions, "number of revolutions")->check(CLI::PositiveNumber);
  app.add_option("--sigma-arcsec", sigma_arcsec, "hit-angle noise, arc-seconds (default: the calibration's sigma)");
  app.add_option("--dropout", dropout, "probability a receiver is occluded per revolution")->check(CLI::Range(0.0, 1.0));
  app.add_option("--speed", speed, "circle trajectory speed, m/s");
  app.add_option("--spacing-s", spacing, "time between revolutions (default: one period; random poses: 10 s)");
  app.add_option("--seed", seed, "random seed");
  app.add_flag("--freeze", freeze, "freeze the pose over each revolution (no motion within a revolution)");
  auto* timing_opt = app.add_option("--timing", timing_path, "output timing CSV");
  app.add_option("--truth", truth_path, "output truth CSV");
  app.add_option("--gyro", gyro_path, "output gyro CSV (t_ns,wx,wy,wz, body frame) of the trajectory (not with --poses/random)");
  app.add_option("--gyro-rate-hz", gyro.rate_hz, "gyro samples per second")->check(CLI::Range(1.0, 10000.0));
  app.add_option("--gyro-sigma", gyro.sigma, "gyro white noise per sample and axis, rad/s")->check(CLI::Range(0.0, 1.0));
  app.add_option("--gyro-bias", gyro.bias, "gyro constant bias, rad/s")->check(CLI::Range(-1.0, 1.0));
  CLI11_PARSE(app, argc, argv);
  if (list_scenarios) {
    for (const auto& n : lps::MotionScenarioNames()) {
      lps::MotionScenario sc;
      lps::MakeMotionScenario(n, &sc, nullptr);
      std::cout << n << "\t" << sc.description << " (" << sc.duration_s << " s)\n";
    }
    return 0;
  }
  if (timing_opt->count() == 0) {
    std::cerr << "error: --timing is required\n";
    return 2;
  }

  lps::Config cfg;
  if (!lps::tools::LoadConfigOrReport(config, &cfg)) return 2;
  const lps::TransmitterConfig* tx = tx_id < 0 ? &cfg.transmitters.front() : cfg.FindTransmitter(tx_id);
  if (!tx) {
    std::cerr << "error: transmitter " << tx_id << " is not in " << cfg.path << "\n";
    return 2;
  }
  lps::SimOptions so;
  so.sigma = sigma_arcsec >= 0 ? sigma_arcsec * lps::kArcsec : tx->calib.sigma;
  so.dropout = dropout;
  so.freeze_pose = freeze;
  so.seed = seed;
  so.revolution_spacing_s = spacing;
  std::vector<lps::SimRevolution> revs;
  lps::Trajectory moving;  // the trajectory, when there is one (for --gyro)
  if (!scenario_name.empty()) {
    lps::MotionScenario sc;
    std::string err;
    if (!lps::MakeMotionScenario(scenario_name, &sc, &err)) {
      std::cerr << "error: --scenario: " << err << "\n";
      return 2;
    }
    lps::SimOptions sso = sc.sim;
    if (app.count("--sigma-arcsec")) sso.sigma = so.sigma;
    if (app.count("--dropout")) sso.dropout = dropout;
    if (app.count("--seed")) sso.seed = seed;
    sso.freeze_pose = freeze;
    so = sso;
    revs = lps::SimulateScenario(sc, tx->calib, cfg.landmarks, &sso, app.count("--revolutions") ? revolutions : 0);
    moving = sc.trajectory;
    seed = sso.seed;
    for (const auto& e : sc.events) {
      std::cerr << "lps_sim: scenario event " << lps::ToString(e.type) << " at t = " << e.t_s << " s";
      if (e.type == lps::ScenarioEventType::kGap) std::cerr << " (" << e.duration_s << " s without data)";
      if (e.type == lps::ScenarioEventType::kColdStart) std::cerr << " (an estimator restart: not in the CSV)";
      std::cerr << "\n";
    }
  } else if (!poses_path.empty() || trajectory == "random") {
    std::vector<lps::Pose> poses;
    if (!poses_path.empty()) {
      std::map<std::pair<int, int64_t>, lps::Pose> truth;
      lps::CsvReadStats st;
      std::string err;
      if (!lps::ReadTruthCsv(poses_path, &truth, &st, [](const std::string& m) { std::cerr << "warning: " << m << "\n"; },
                             &err)) {
        std::cerr << "error: " << err << "\n";
        return 2;
      }
      for (const auto& [k, p] : truth) poses.push_back(p);
      if (st.skipped) std::cerr << "skipped " << st.skipped << " malformed pose rows\n";
    } else {
      std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ULL);
      for (int i = 0; i < revolutions; ++i) poses.push_back(lps::RandomPose(rng));
    }
    if (spacing == 0) so.revolution_spacing_s = 10.0;
    lps::Simulator sim(tx->calib, cfg.landmarks, so);
    revs = sim.RunPoses(poses);
  } else {
    lps::CircleWeave traj;
    traj.speed = speed;
    lps::Simulator sim(tx->calib, cfg.landmarks, so);
    revs = sim.Run(traj, revolutions);
    moving = traj;
  }
  if (!gyro_path.empty()) {
    if (!moving) {
      std::cerr << "error: --gyro needs a trajectory (--scenario or --trajectory circle), not independent poses\n";
      return 2;
    }
    std::ofstream gf(gyro_path);
    if (!gf) {
      std::cerr << "error: cannot write " << gyro_path << "\n";
      return 2;
    }
    gyro.seed = seed + 1;
    const double t_end = revs.empty() ? 0.0 : (revs.back().t0 - so.start_ns) * 1e-9 + lps::kTwoPi / tx->calib.omega;
    const auto samples = lps::SimulateGyro(moving, 0.0, t_end, so.start_ns, gyro);
    lps::WriteRateHeader(gf);
    for (const auto& r : samples) lps::WriteRateRow(gf, r);
    std::cerr << "lps_sim: " << samples.size() << " gyro samples at " << gyro.rate_hz << " Hz, sigma " << gyro.sigma
              << " rad/s, bias " << gyro.bias << " rad/s -> " << gyro_path << "\n";
  }
  std::ofstream tf(timing_path);
  if (!tf) {
    std::cerr << "error: cannot write " << timing_path << "\n";
    return 2;
  }
  lps::WriteTimingHeader(tf);
  size_t hits = 0;
  for (const auto& r : revs) {
    lps::WriteTimingRows(tf, r);
    hits += r.hits.size();
  }
  if (!truth_path.empty()) {
    std::ofstream gf(truth_path);
    if (!gf) {
      std::cerr << "error: cannot write " << truth_path << "\n";
      return 2;
    }
    lps::WriteTruthHeader(gf);
    for (const auto& r : revs) lps::WriteTruthRow(gf, r.transmitter_id, r.sweep, r.truth);
  }
  std::cerr << "lps_sim: " << revs.size() << " revolutions, " << hits << " receiver hits, sigma "
            << so.sigma / lps::kArcsec << " arcsec, seed " << seed << (freeze ? ", frozen pose" : "")
            << (scenario_name.empty() ? "" : ", scenario " + scenario_name) << " -> "
            << timing_path << "\n";
  return 0;
}
