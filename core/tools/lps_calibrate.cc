// lps_calibrate: offline self-calibration (docs/calibration.md). Reads a
// configuration (the starting values, and which landmarks are held as
// surveyed) and a timing CSV recorded at stations or along a drive, adjusts
// every pose, the landmarks not held and optionally the laser planes (Ceres,
// pose blocks eliminated by the Schur complement), and writes the updated
// configuration, a Markdown report and the same numbers as JSON.
//
// Exit status: 0 calibrated; 1 the calibration failed (gauge, excitation,
// convergence, motion refits that did not settle, residuals the noise does
// not explain: the message says what is missing; the report and JSON are
// still written, the configuration not); 2 bad input or usage.
#include "calibrate_stations.h"
#include "tool_util.h"

#include <lps/calibration_ba.h>
#include <lps/csv.h>
#include <lps/plugin_host.h>

#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

namespace {

bool WriteFile(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  if (!f) return false;
  f << text;
  return static_cast<bool>(f);
}

// "A,B,metres[,sigma_mm]"
bool ParseDistance(const std::string& s, lps::calib::DistanceConstraint* d, std::string* why) {
  std::vector<std::string> f;
  std::stringstream ss(s);
  std::string x;
  while (std::getline(ss, x, ',')) f.push_back(x);
  if (f.size() != 3 && f.size() != 4) {
    *why = "expected ID_A,ID_B,METRES[,SIGMA_MM], got '" + s + "'";
    return false;
  }
  try {
    size_t p = 0;
    d->id_a = std::stoi(f[0], &p);
    d->id_b = std::stoi(f[1], &p);
    d->distance = std::stod(f[2], &p);
    if (f.size() == 4) d->sigma = std::stod(f[3], &p) * 1e-3;
  } catch (const std::exception&) {
    *why = "expected ID_A,ID_B,METRES[,SIGMA_MM], got '" + s + "'";
    return false;
  }
  if (!(d->distance > 0) || !(d->sigma > 0)) {
    *why = "distance and sigma must be > 0 in '" + s + "'";
    return false;
  }
  return true;
}

std::string Sec(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", s);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"lps_calibrate: survey the receivers and calibrate the planes from a recording (bundle adjustment)"};
  std::string config, input, out_config, report, json, motion = "stations", loss = "huber", solver = "sparse_schur",
                                                      plugin_dir;
  std::vector<int> hold;
  std::vector<std::string> distances;
  int tx_id = -1, min_station = 10, threads = 1, max_iter = 100, motion_window = lps::calib::CalibrationOptions().twist_window,
      motion_refits = lps::calib::CalibrationOptions().twist_refits,
      motion_degree = lps::calib::CalibrationOptions().twist_degree;
  double station_arcsec = 30, loss_scale = 3, outlier = 5;
  bool planes = false, quiet = false, one_pass = false;
  app.add_option("--config", config, "configuration YAML: starting values and survey marks (default: the reference)");
  app.add_option("--input,-i", input, "timing CSV of the calibration recording")->required();
  app.add_option("--out-config", out_config, "updated configuration YAML to write");
  app.add_option("--report", report, "Markdown report to write");
  app.add_option("--json", json, "JSON report to write");
  app.add_option("--transmitter", tx_id, "transmitter to calibrate (default: the only one configured)");
  app.add_option("--motion", motion, "stations: revolutions at rest at a set of stations; moving: one pose per revolution")
      ->check(CLI::IsMember({"stations", "moving"}));
  app.add_option("--motion-window", motion_window,
                 "moving: revolutions either side over which each revolution's motion is fitted")
      ->check(CLI::PositiveNumber);
  app.add_option("--motion-degree", motion_degree,
                 "moving: 3 fits cubics in time to the neighbours (unbiased on a turning path), 2 quadratics")
      ->check(CLI::Range(2, 3));
  app.add_option("--motion-refits", motion_refits, "moving: adjustments with the motion refitted from the adjusted poses")
      ->check(CLI::NonNegativeNumber);
  app.add_flag("--planes", planes, "also estimate the two planes (plane 1: tilt; plane 2: normal and d)");
  app.add_option("--hold", hold, "landmark ids held as surveyed (fixed); every other is estimated (default: the "
                                 "configuration's survey marks)")
      ->delimiter(',');
  app.add_option("--distance", distances, "known distance ID_A,ID_B,METRES[,SIGMA_MM] (repeatable; sigma 0.1 mm)");
  app.add_option("--loss", loss, "robust loss on the hit-angle residuals")->check(CLI::IsMember({"huber", "cauchy", "none"}));
  app.add_option("--loss-scale", loss_scale, "robust loss scale, in sigma")->check(CLI::PositiveNumber);
  app.add_option("--outlier-threshold", outlier, "a hit with |residual| above this many sigma is an outlier")
      ->check(CLI::PositiveNumber);
  app.add_flag("--one-pass", one_pass, "do not re-solve without the outliers of the first pass");
  app.add_option("--linear-solver", solver, "Ceres linear solver (pose blocks eliminated)")
      ->check(CLI::IsMember({"sparse_schur", "iterative_schur", "dense_schur"}));
  app.add_option("--threads", threads, "Ceres threads")->check(CLI::PositiveNumber);
  app.add_option("--max-iterations", max_iter, "Ceres iterations per pass")->check(CLI::PositiveNumber);
  app.add_option("--station-tolerance-arcsec", station_arcsec,
                 "stations: revolutions whose hit angles stay within this of a station's first belong to it")
      ->check(CLI::PositiveNumber);
  app.add_option("--min-station-revolutions", min_station, "stations: shorter stations are transit, left out")
      ->check(CLI::PositiveNumber);
  app.add_option("--plugin-dir", plugin_dir, "solver plugin directory (starting poses)");
  app.add_flag("--quiet,-q", quiet, "no progress on the terminal");
  std::string input_format = "timing";
  lps::tools::StationCalibrateArgs sta;
  app.add_option("--input-format", input_format,
                 "timing (a timing CSV; default) or cflog (Crazyflie logs of a body moved through a site of fixed "
                 "transmitters: calibrates the transmitters' poses, docs/bodies.md)")
      ->check(CLI::IsMember({"timing", "cflog"}));
  app.add_option("--more-input", sta.inputs, "cflog: further logs of the same site (repeatable)");
  app.add_option("--body", sta.body, "cflog: the recorded body (default: the site's only body)");
  app.add_option("--reference", sta.options.reference_transmitter,
                 "cflog: the transmitter held as the frame (default: the first configured)");
  std::vector<double> ref_pose;
  app.add_option("--reference-pose", ref_pose,
                 "cflog: X,Y,Z,YAW_DEG: the frame is where the body stood at this pose (level, turned by YAW about z) "
                 "from --reference-time for --reference-duration in the first log; no transmitter is held")
      ->delimiter(',')
      ->expected(4);
  app.add_option("--reference-time", sta.options.reference_time_s,
                 "cflog: seconds on the first log's clock at which the reference window starts");
  app.add_option("--reference-duration", sta.options.reference_duration_s, "cflog: the reference window's length (s)")
      ->check(CLI::NonNegativeNumber);
  app.add_flag("--factory-terms", sta.options.estimate_factory_terms,
               "cflog: also estimate each sweep's phase, tilt, gibmag and gibphase");
  app.add_flag("--no-covariance", [&](int64_t) { sta.options.compute_covariance = false; },
               "cflog: skip the transmitters' pose covariance");
  app.add_flag("--no-gyro", sta.no_gyro, "cflog: leave the logs' gyro out");
  CLI11_PARSE(app, argc, argv);
  if (input_format == "cflog") {
    if (config.empty()) {
      std::fprintf(stderr, "error: --input-format cflog needs --config (a site of fixed transmitters)\n");
      return 2;
    }
    sta.config = config;
    sta.inputs.insert(sta.inputs.begin(), input);
    sta.out_config = out_config;
    sta.quiet = quiet;
    sta.options.num_threads = threads;
    sta.options.max_iterations = max_iter;
    if (!ref_pose.empty()) {
      sta.options.use_reference_pose = true;
      sta.options.reference_pose.T = lps::Vec3(ref_pose[0], ref_pose[1], ref_pose[2]);
      sta.options.reference_pose.C =
          Eigen::AngleAxisd(ref_pose[3] * lps::kDeg, lps::Vec3::UnitZ()).toRotationMatrix();
    }
    return lps::tools::CalibrateStationsTool(sta);
  }
  std::string command;
  for (int i = 0; i < argc; ++i) command += (i ? " " : "") + std::string(i ? argv[i] : "lps_calibrate");

  lps::Config cfg;
  if (config.empty()) config = lps::DefaultConfigPath();
  if (!lps::tools::LoadConfigOrReport(config, &cfg)) return 2;
  std::string yaml_text;
  {
    std::ifstream f(config);
    std::stringstream ss;
    ss << f.rdbuf();
    yaml_text = ss.str();
  }
  lps::PluginHost host;
  std::string err;
  const std::string dir =
      !plugin_dir.empty() ? plugin_dir : (!cfg.plugin_dir.empty() ? cfg.plugin_dir : lps::PluginHost::DefaultPluginDir());
  if (!host.LoadDirectory(dir, &err) && host.Available().empty()) {
    std::cerr << "error: " << err << "\n";
    return 2;
  }
  auto say = [&](const std::string& s) {
    if (!quiet) std::cerr << s << "\n";
  };

  const auto t0 = std::chrono::steady_clock::now();
  std::vector<lps::TimedRevolution> revs;
  lps::CsvReadStats st;
  int reported = 0;
  auto warn = [&](const std::string& m) {
    if (++reported <= 50) std::cerr << "warning: " << m << "\n";
  };
  if (!lps::ReadTimingCsv(input, &revs, &st, warn, &err)) {
    std::cerr << "error: " << err << "\n";
    return 2;
  }
  say("read " + std::to_string(revs.size()) + " revolutions (" + std::to_string(st.rows) + " rows, " +
      std::to_string(st.skipped) + " malformed skipped) from " + input);

  lps::calib::RecordingOptions ro;
  ro.motion = motion == "moving" ? lps::calib::RecordingOptions::Motion::kMoving
                                 : lps::calib::RecordingOptions::Motion::kStations;
  ro.transmitter_id = tx_id;
  ro.station_tolerance_rad = station_arcsec * lps::kArcsec;
  ro.min_station_revolutions = min_station;
  lps::calib::CalibrationInput in;
  lps::calib::RecordingSummary rs;
  if (!lps::calib::PrepareRecording(revs, cfg, host, ro, input, &in, &rs, &err)) {
    std::cerr << "error: " << err << "\n";
    return 2;
  }
  for (const auto& w : rs.warnings) std::cerr << "warning: " << w << "\n";
  say("starting poses in " + Sec(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()) +
      " s: " + std::to_string(rs.revolutions_used) + " revolutions used in " + std::to_string(in.blocks.size()) +
      " pose blocks (" + motion + "); " + std::to_string(rs.no_start_pose) + " without a starting pose (" +
      std::to_string(rs.start_pose_outliers) + " of them more than " + Sec(1e3 * ro.start_pose_outlier_m) +
      " mm from their neighbours'), " +
      std::to_string(rs.transit_revolutions) + " in transit, " + std::to_string(rs.hits_skipped) + " hits skipped");
  if (!lps::calib::ApplyHold(hold, &in, &err)) {
    std::cerr << "error: " << err << "\n";
    return 2;
  }
  for (const auto& s : distances) {
    lps::calib::DistanceConstraint d;
    if (!ParseDistance(s, &d, &err)) {
      std::cerr << "error: --distance: " << err << "\n";
      return 2;
    }
    in.distances.push_back(d);
  }

  lps::calib::CalibrationOptions o;
  o.estimate_planes = planes;
  o.loss = loss == "huber"    ? lps::calib::CalibrationOptions::Loss::kHuber
           : loss == "cauchy" ? lps::calib::CalibrationOptions::Loss::kCauchy
                              : lps::calib::CalibrationOptions::Loss::kNone;
  o.loss_scale = loss_scale;
  o.outlier_threshold = outlier;
  o.two_pass = !one_pass;
  o.linear_solver = solver == "sparse_schur"      ? lps::calib::CalibrationOptions::LinearSolver::kSparseSchur
                    : solver == "iterative_schur" ? lps::calib::CalibrationOptions::LinearSolver::kIterativeSchur
                                                  : lps::calib::CalibrationOptions::LinearSolver::kDenseSchur;
  o.num_threads = threads;
  o.max_iterations = max_iter;
  o.twist_window = motion_window;
  o.twist_refits = motion_refits;
  o.twist_degree = motion_degree;
  if (!quiet) o.progress = [](const std::string& s) { std::cerr << s << "\n"; };
  const lps::calib::CalibrationResult r = lps::calib::Calibrate(in, o);

  const int tx = in.calib.id;
  bool ok_write = true;
  auto write = [&](const std::string& path, const std::string& text, const char* what) {
    if (path.empty()) return;
    if (!WriteFile(path, text)) {
      std::cerr << "error: cannot write " << what << " " << path << "\n";
      ok_write = false;
    } else {
      say("wrote " + std::string(what) + " " + path);
    }
  };
  write(report, lps::calib::MarkdownReport(in, r, command), "report");
  write(json, lps::calib::JsonReport(in, r, command), "JSON");
  if (r.status != lps::calib::CalibrationStatus::kOk) {
    std::cerr << "error: " << lps::calib::ToString(r.status) << ": " << r.message << "\n";
    return 1;
  }
  write(out_config, lps::calib::UpdatedConfigYaml(yaml_text, tx, r), "configuration");
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("lps_calibrate: %d revolutions, %d pose blocks, %zu receiver hits: OK in %.2f s (adjustment %.2f s, "
              "covariance %.2f s, %d iterations)\n",
              r.revolutions, r.blocks, in.hits.size(), total, r.solve_seconds, r.covariance_seconds, r.iterations);
  std::printf("  residual RMS %.3f -> %.3f sigma, chi2/dof %.3f; %zu outlier hits, %zu revolutions rejected, %zu "
              "receivers flagged\n",
              r.initial.rms_sigma, r.final_.rms_sigma, r.chi2_per_dof, r.outliers.size(), r.rejected_revolutions.size(),
              r.flagged_receivers.size());
  for (const auto& e : r.landmarks) {
    if (e.role == lps::calib::LandmarkEstimate::Role::kFixed) continue;
    const lps::Vec3 s = e.cov.diagonal().cwiseMax(0).cwiseSqrt() * 1e3;
    std::printf("  landmark %d: (%.6f, %.6f, %.6f) m, shift %.3f mm, sigma (%.4f, %.4f, %.4f) mm\n", e.id,
                e.estimate.x(), e.estimate.y(), e.estimate.z(), 1e3 * (e.estimate - e.start).norm(), s.x(), s.y(), s.z());
  }
  for (int m = 0; m < 2 && r.planes[m].estimated; ++m) {
    const auto& p = r.planes[m];
    std::printf("  plane %d: (%.9f, %.9f, %.9f, %.8f), normal moved %.2f arcsec, d %.4f mm; sigma %.3f arcsec, %.5f mm\n",
                m + 1, p.estimate.n.x(), p.estimate.n.y(), p.estimate.n.z(), p.estimate.d,
                std::atan2(p.start.n.cross(p.estimate.n).norm(), p.start.n.dot(p.estimate.n)) / lps::kArcsec,
                1e3 * (p.estimate.d - p.start.d), p.sigma_normal / lps::kArcsec, p.sigma_d * 1e3);
  }
  return ok_write ? 0 : 2;
}
