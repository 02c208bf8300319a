// lps_solve: reads a configuration and a timing CSV, solves every revolution
// with the transmitter's chain (or --solver), writes a pose CSV. Malformed
// rows are reported with their line number and skipped; the run goes on and
// ends with a count. With --truth it prints errors against truth.
#include "solve_bodies.h"
#include "tool_util.h"

#include <lps/csv.h>
#include <lps/pipeline.h>
#include <lps/plugin_host.h>
#include <lps/timing.h>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>

namespace {

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5));
  return v[i];
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"lps_solve: solve timing CSV revolutions offline"};
  std::string config, input, output, solver, plugin_dir, truth_path, estimator, gyro_path;
  int gyro_tx = -1;
  bool list = false, quiet = false;
  std::string input_format = "timing";
  lps::tools::BodySolveArgs cf;
  app.add_option("--config", config, "configuration YAML (default: the reference configuration)");
  app.add_option("--input,-i", input, "timing CSV");
  app.add_option("--output,-o", output, "pose CSV to write");
  app.add_option("--solver", solver, "solver or chain (a>b) for every transmitter, overriding the configuration");
  app.add_option("--estimator", estimator, "tracker or chain, overriding the configuration's tracking.estimator")
      ->check(CLI::IsMember({"tracker", "chain"}));
  app.add_option("--plugin-dir", plugin_dir, "solver plugin directory (default: configuration, then next to the binary)");
  app.add_option("--truth", truth_path, "truth CSV: print errors against it");
  app.add_option("--gyro", gyro_path, "gyro CSV t_ns,wx,wy,wz (hub clock, body frame, rad/s): angular-rate input of the tracker");
  app.add_option("--gyro-transmitter", gyro_tx, "transmitter the gyro is mounted on (default: the first configured)");
  app.add_option("--input-format", input_format,
                 "timing (a timing CSV; the default), cflog (a Crazyflie uSD log) or angles (an angle CSV "
                 "t_ns,transmitter_id,sensor,sweep,angle_rad); cflog and angles take a site configuration of fixed "
                 "transmitters and bodies (docs/bodies.md)")
      ->check(CLI::IsMember({"timing", "cflog", "angles"}));
  app.add_option("--write-angles", cf.write_angles, "cflog: also write the log's hits as an angle CSV");
  app.add_option("--body", cf.body, "cflog: the body the log's sensors belong to (default: the site's only body)");
  app.add_flag("--corrected-angles", cf.corrected,
               "cflog: use the firmware's corrected angles (with use_factory_terms: false in the site)");
  app.add_flag("--no-gyro", cf.no_gyro, "cflog: leave the log's gyro out");
  app.add_flag("--list-solvers", list, "list the available solvers and exit");
  app.add_flag("--quiet,-q", quiet, "print only the summary");
  CLI11_PARSE(app, argc, argv);
  if (input_format != "timing") {
    if (config.empty() || input.empty() || output.empty()) {
      std::cerr << "error: --input-format " << input_format << " needs --config (a site), --input and --output\n";
      return 2;
    }
    cf.format = input_format;
    cf.config = config;
    cf.input = input;
    cf.output = output;
    cf.quiet = quiet;
    return lps::tools::SolveBodies(cf);
  }

  lps::Config cfg;
  if (!lps::tools::LoadConfigOrReport(config, &cfg)) return 2;
  lps::PluginHost host;
  std::string err;
  const std::string dir =
      !plugin_dir.empty() ? plugin_dir : (!cfg.plugin_dir.empty() ? cfg.plugin_dir : lps::PluginHost::DefaultPluginDir());
  if (!host.LoadDirectory(dir, &err)) {
    std::cerr << (host.Available().empty() ? "error: " : "warning: ") << err << "\n";
    if (host.Available().empty()) return 2;
  }
  if (list) {
    // One line per solver: name, needs (declared by the plugin), description;
    // then where it came from and what it was built with.
    for (const auto& n : host.Available()) {
      const lps::SolverPlugin* p = host.Find(n);
      std::cout << n << "  [" << host.NeedsString(n) << "]  " << p->description << "\n"
                << "    " << host.PathOf(n) << " (" << lps::PluginHost::DescribeBuild(p->build) << ")\n";
    }
    for (const auto& e : host.errors()) std::cout << "not loaded: " << e << "\n";
    return 0;
  }
  if (input.empty() || output.empty()) {
    std::cerr << "error: --input and --output are required (see --help)\n";
    return 2;
  }
  if (!quiet) std::cerr << "plugins in " << dir << ": " << host.AvailableList() << "\n";

  struct Tx {
    std::unique_ptr<lps::Pipeline> pipeline;
    std::unique_ptr<lps::OmegaEstimator> omega;
  };
  std::map<int, Tx> txs;
  if (estimator == "chain") cfg.tracking.estimator = lps::TrackingOptions::Estimator::kChain;
  if (estimator == "tracker") cfg.tracking.estimator = lps::TrackingOptions::Estimator::kTracker;
  for (auto t : cfg.transmitters) {
    if (!solver.empty()) t.chain = lps::tools::SplitChain(solver);
    auto p = lps::Pipeline::Create(host, t, cfg, &err);
    if (!p) {
      std::cerr << "error: " << err << "\n";
      return 2;
    }
    if (!quiet) std::cerr << "transmitter " << t.calib.id << ": chain " << p->ChainString()
                          << (p->tracker() ? " (seeds the tracker)" : "") << "\n";
    txs[t.calib.id] = {std::move(p), std::make_unique<lps::OmegaEstimator>(t.calib.omega, t.calib.omega_tolerance)};
  }

  std::vector<lps::TimedRevolution> revs;
  lps::CsvReadStats st;
  int reported = 0;
  auto warn = [&](const std::string& m) {
    if (++reported <= 50 || !quiet) std::cerr << "warning: " << m << "\n";
  };
  if (!lps::ReadTimingCsv(input, &revs, &st, warn, &err)) {
    std::cerr << "error: " << err << "\n";
    return 2;
  }
  std::map<std::pair<int, int64_t>, lps::Pose> truth;
  if (!truth_path.empty()) {
    lps::CsvReadStats ts;
    if (!lps::ReadTruthCsv(truth_path, &truth, &ts, warn, &err)) {
      std::cerr << "error: " << err << "\n";
      return 2;
    }
  }

  std::vector<lps::TimedRate> gyro;
  lps::CsvReadStats gs;
  if (!gyro_path.empty()) {
    if (gyro_tx < 0 && !cfg.transmitters.empty()) gyro_tx = cfg.transmitters.front().calib.id;
    if (!txs.count(gyro_tx)) {
      std::cerr << "error: --gyro-transmitter " << gyro_tx << " is not in the configuration\n";
      return 2;
    }
    if (!lps::ReadRateCsv(gyro_path, &gyro, &gs, warn, &err)) {
      std::cerr << "error: " << err << "\n";
      return 2;
    }
    if (!quiet) std::cerr << "gyro: " << gyro.size() << " samples for transmitter " << gyro_tx << "\n";
  }
  std::vector<lps::RateSample> rates;

  std::ofstream out(output);
  if (!out) {
    std::cerr << "error: cannot write " << output << "\n";
    return 2;
  }
  lps::WritePoseHeader(out);
  std::map<std::string, int> by_status;
  int skipped_hits = 0, skipped_revs = 0;
  std::vector<double> pos_err, rot_err, solve_us;
  std::vector<lps::Observation> obs;
  lps::SolveResult res;
  std::string stages;
  int64_t t_origin = revs.empty() ? 0 : (revs.front().hits.empty() ? 0 : revs.front().hits.front().t0);
  for (const auto& rev : revs) {
    auto it = txs.find(rev.transmitter_id);
    if (it == txs.end()) {
      warn(input + ":" + std::to_string(rev.first_line) + ": transmitter " + std::to_string(rev.transmitter_id) +
           " is not in the configuration; revolution " + std::to_string(rev.sweep) + " skipped");
      skipped_hits += static_cast<int>(rev.hits.size());
      ++skipped_revs;
      continue;
    }
    Tx& tx = it->second;
    const auto& cal = tx.pipeline->calib();
    // The strobe of a revolution: the hub reports it per hit; they must agree.
    const int64_t t0 = rev.hits.front().t0;
    const double omega = tx.omega->Update(t0);
    obs.clear();
    for (const auto& h : rev.hits) {
      const std::string where = input + ": transmitter " + std::to_string(rev.transmitter_id) + " sweep " +
                                std::to_string(rev.sweep) + " receiver " + std::to_string(h.receiver_id);
      const lps::Landmark* lm = tx.pipeline->landmarks().Find(h.receiver_id);
      if (!lm) {
        warn(where + ": unknown receiver id; hit skipped");
        ++skipped_hits;
        continue;
      }
      if (h.t0 != t0) {
        warn(where + ": strobe time differs from the revolution's first hit; hit skipped");
        ++skipped_hits;
        continue;
      }
      lps::Observation o;
      o.receiver_id = h.receiver_id;
      o.landmark = lm->p;
      std::string e;
      if (!lps::TimingToAngles(h, omega, &o.theta[0], &o.theta[1], &e)) {
        warn(input + ": transmitter " + std::to_string(rev.transmitter_id) + " sweep " + std::to_string(rev.sweep) +
             ": " + e + "; hit skipped");
        ++skipped_hits;
        continue;
      }
      // Moving, a hit near the strobe can fall into the next revolution, so a
      // receiver can be reported twice; the tracker uses each hit at its own
      // instant (the chain alone cannot, and a third report is an error).
      int seen = 0;
      for (const auto& x : obs) seen += x.receiver_id == o.receiver_id;
      if (seen >= (tx.pipeline->tracker() ? 2 : 1)) {
        warn(where + ": receiver appears " + std::to_string(seen + 1) + " times in the revolution; hit skipped");
        ++skipped_hits;
        continue;
      }
      obs.push_back(o);
    }
    rates.clear();
    if (rev.transmitter_id == gyro_tx && !gyro.empty()) {
      // This revolution's samples: [t0, t0 + one period).
      const int64_t t_end = t0 + static_cast<int64_t>(std::llround(lps::kTwoPi / omega * 1e9));
      auto g = std::lower_bound(gyro.begin(), gyro.end(), t0,
                                [](const lps::TimedRate& r, int64_t t) { return r.t_ns < t; });
      for (; g != gyro.end() && g->t_ns < t_end; ++g) {
        lps::RateSample r;
        r.t = (g->t_ns - t0) * 1e-9;
        r.w = g->w;
        rates.push_back(r);
      }
    }
    (void)cal;
    tx.pipeline->Solve(obs.data(), static_cast<int>(obs.size()), omega, (t0 - t_origin) * 1e-9, &res, &stages,
                       rates.empty() ? nullptr : rates.data(), static_cast<int>(rates.size()));
    lps::WritePoseRow(out, rev.transmitter_id, rev.sweep, res, stages);
    by_status[lps::ToString(res.status)]++;
    solve_us.push_back(res.solve_ns * 1e-3);
    if (!quiet && !lps::HasPose(res.status))
      std::cerr << "transmitter " << rev.transmitter_id << " sweep " << rev.sweep << ": " << lps::ToString(res.status)
                << ": " << res.message << "\n";
    auto tr = truth.find({rev.transmitter_id, rev.sweep});
    if (tr != truth.end() && lps::HasPose(res.status)) {
      pos_err.push_back((res.pose.T - tr->second.T).norm());
      rot_err.push_back(lps::RotationDistance(res.pose.C, tr->second.C));
    }
  }

  std::printf("lps_solve: %zu revolutions from %s -> %s\n", revs.size(), input.c_str(), output.c_str());
  std::printf("  statuses:");
  for (const auto& [s, n] : by_status) std::printf(" %s=%d", s.c_str(), n);
  std::printf("\n  skipped: %d malformed rows, %d hits, %d revolutions\n", st.skipped, skipped_hits, skipped_revs);
  if (!gyro_path.empty())
    std::printf("  gyro: %zu samples read from %s, %d malformed rows skipped\n", gyro.size(), gyro_path.c_str(), gs.skipped);
  if (!solve_us.empty())
    std::printf("  solve time: median %.1f us, p99 %.1f us\n", Percentile(solve_us, 0.5), Percentile(solve_us, 0.99));
  if (!pos_err.empty()) {
    double ss = 0, rs = 0;
    for (double e : pos_err) ss += e * e;
    for (double e : rot_err) rs += e * e;
    std::printf("  vs truth (%zu poses): position RMS %.3f mm, median %.3f mm, max %.3f mm; rotation RMS %.5f deg, max %.5f deg\n",
                pos_err.size(), 1e3 * std::sqrt(ss / pos_err.size()), 1e3 * Percentile(pos_err, 0.5),
                1e3 * *std::max_element(pos_err.begin(), pos_err.end()), std::sqrt(rs / rot_err.size()) / lps::kDeg,
                *std::max_element(rot_err.begin(), rot_err.end()) / lps::kDeg);
  }
  return 0;
}
