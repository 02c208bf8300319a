// lps_accuracy: the accuracy evaluation of every solver against the Cramér–Rao bound.
//
//  1. Monte Carlo over random poses in the working volume (lps::Volume,
//     lps::RandomPose), reference calibration and six landmarks, sigma = 1", 2",
//     5": per solver position RMSE (mm), orientation RMSE (deg), failure rate,
//     median solve time, RMSE / CRB (CRB = lps::PoseCovariance at the true pose).
//  2. The wMPS paper's repeatability experiment: 500 repeated solves at one
//     fixed pose, std per axis (x, y, z, yaw, pitch, roll) with 3, 4 and 6
//     landmarks, beside the paper's numbers.
//  3. A moving transmitter (0.2 m/s, yaw rate up to ~20 deg/s, sigma = 2"):
//     frozen-pose solvers vs motion-aware ml_refine (history twist, joint yaw
//     rate, and the true twist as a gyro/odometry input would give it), against
//     the Cramér–Rao bound of the joint model (pose + yaw rate).
//  4. Tracking: the default configuration's Pipeline over every
//     motion scenario (lps/motion_scenarios.h) through lps::EvaluateTracking:
//     RMSE / static single-revolution CRLB, mean NEES, chi^2 gate, OK %,
//     wrong OK poses, noise-free model error, first OK pose after events.
//
// Every solver is loaded through lps::PluginHost; missing plugins are skipped
// with a note. Output: report.md and report.json in --out-dir.
#include <lps/config.h>
#include <lps/model.h>
#include <lps/motion_scenarios.h>
#include <lps/pipeline.h>
#include <lps/plugin_host.h>
#include <lps/simulator.h>
#include <lps/solver.h>
#include <lps/timing.h>
#include <lps/track_eval.h>

#include <CLI/CLI.hpp>
#include <Eigen/Cholesky>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace {

using namespace lps;
using json = nlohmann::json;

// A solver entry: stages run in order, each seeded by the previous one's pose;
// `timed_from` is the first stage whose time counts (ml_refine "seeded by
// closed_form_3pt" times only ml_refine).
struct Entry {
  std::string label;
  std::vector<std::string> stages;
  size_t timed_from = 0;
  std::vector<std::unique_ptr<Solver>> solvers;
};

struct Trial {
  bool ok = false;
  double e_pos2 = 0, e_rot2 = 0;
  double crb_pos = 0, crb_rot = 0;
  double ns = 0;
};

SolveStatus RunEntry(Entry& e, const SolveInput& in0, SolveResult* out, double* ns, const Pose* prior = nullptr) {
  SolveInput in = in0;
  in.prior = prior;
  Pose seed;
  SolveStatus s = SolveStatus::INTERNAL_ERROR;
  *ns = 0;
  for (size_t i = 0; i < e.solvers.size(); ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    s = e.solvers[i]->Solve(in, out);
    const auto t1 = std::chrono::steady_clock::now();
    if (i >= e.timed_from) *ns += std::chrono::duration<double, std::nano>(t1 - t0).count();
    if (!HasPose(s)) return s;
    seed = out->pose;
    in.prior = &seed;
  }
  return s;
}

std::vector<Observation> Noisy(const TransmitterCalibration& cal, const LandmarkMap& map, const Pose& pose,
                               double sigma, std::mt19937_64& rng, const std::vector<int>& ids = {}) {
  std::normal_distribution<double> g(0, 1);
  std::vector<Observation> obs;
  for (const auto& h : ExactHits(cal, map, pose)) {
    const double n1 = g(rng), n2 = g(rng);
    if (!ids.empty() && std::find(ids.begin(), ids.end(), h.receiver_id) == ids.end()) continue;
    Observation o;
    o.receiver_id = h.receiver_id;
    o.landmark = h.landmark;
    o.theta[0] = WrapTwoPi(h.theta[0] + sigma * n1);
    o.theta[1] = WrapTwoPi(h.theta[1] + sigma * n2);
    obs.push_back(o);
  }
  return obs;
}

Mat6 Crb(const TransmitterCalibration& cal, const Pose& pose, const std::vector<Observation>& obs, double sigma,
         bool* ok) {
  std::vector<Vec3> pts;
  for (const auto& o : obs) pts.push_back(o.landmark);
  Mat6 c = Mat6::Zero();
  *ok = PoseCovariance(cal, pose, pts.data(), static_cast<int>(pts.size()), sigma, &c);
  return c;
}

// Position-block trace of the CRB of the moving model: hit m at its own
// instant t_m under the twist, parameters pose (6) and, with `rate`, the yaw
// rate about the vertical N axis (7).
double MovingBound(const TransmitterCalibration& cal, const Pose& pose, const Twist& tw,
                   const std::vector<Observation>& obs, double omega, bool rate) {
  Eigen::Matrix<double, 7, 7> info = Eigen::Matrix<double, 7, 7>::Zero();
  for (const auto& o : obs) {
    for (int m = 0; m < 2; ++m) {
      const double t = o.theta[m] / omega;
      const Pose pm = Propagate(pose, tw, t);
      const Eigen::Matrix<double, 1, 6> j6 = HitAngleJacobian(cal, pm, o.landmark).row(m);
      Eigen::Matrix<double, 1, 7> j;
      j.head<6>() = j6;  // rotation of C0 ~ rotation of C(t) to O(|w| t)
      j(6) = j6(5) * t;  // d/d w_z: rotation t * e_z
      info.noalias() += j.transpose() * j;
    }
  }
  const int dim = rate ? 7 : 6;
  const Eigen::MatrixXd inf = info.topLeftCorner(dim, dim);
  const Eigen::MatrixXd cov = inf.ldlt().solve(Eigen::MatrixXd::Identity(dim, dim)) * cal.sigma * cal.sigma;
  return cov.topLeftCorner<3, 3>().trace();
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

std::string Fmt(const char* f, double x) {
  char b[64];
  std::snprintf(b, sizeof b, f, x);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"lps_accuracy: accuracy of every solver plugin against the Cramér–Rao bound"};
  std::string config_path = DefaultConfigPath();
  std::string plugin_dir = PluginHost::DefaultPluginDir();
  std::string out_dir = ExecutableDir() + "/accuracy_results";
  int trials = 2000, repeats = 500, moving_revs = 310;
  uint64_t seed = 20150415;
  int tracking_revs = 0;
  std::vector<std::string> tracking_scenarios;
  app.add_option("--config", config_path, "configuration (reference layout)");
  app.add_option("--plugin-dir", plugin_dir, "solver plugin directory");
  app.add_option("--out-dir", out_dir, "where report.md and report.json are written");
  app.add_option("--trials", trials, "Monte Carlo poses per sigma (the smoke test uses ~20)");
  app.add_option("--repeats", repeats, "repeated solves at the fixed pose (paper: 500)");
  app.add_option("--moving-revs", moving_revs, "revolutions of the moving-transmitter run (10 are tracking warm-up)");
  app.add_option("--seed", seed, "random seed");
  app.add_option("--tracking-revs", tracking_revs,
                 "revolutions per tracking scenario (default 0: each scenario's own duration)");
  app.add_option("--tracking-scenarios", tracking_scenarios, "tracking scenarios (default: all)");
  CLI11_PARSE(app, argc, argv);
  if (tracking_scenarios.empty()) tracking_scenarios = MotionScenarioNames();
  if (trials < 1 || repeats < 2 || moving_revs < 12) {
    std::cerr << "need --trials >= 1, --repeats >= 2, --moving-revs >= 12\n";
    return 2;
  }

  Config cfg;
  try {
    cfg = LoadConfig(config_path);
  } catch (const std::exception& ex) {
    std::cerr << ex.what() << "\n";
    return 2;
  }
  const TransmitterConfig& tx0 = cfg.transmitters.at(0);
  TransmitterCalibration cal = tx0.calib;
  const LandmarkMap& map = cfg.landmarks;
  PluginHost host;
  std::string err;
  if (!host.LoadDirectory(plugin_dir, &err)) std::cerr << "note: " << err << "\n";
  std::vector<std::string> notes;

  auto make_entry = [&](const std::string& label, const std::vector<std::string>& stages, size_t timed_from,
                        const std::map<std::string, std::map<std::string, std::string>>& opts = {}) {
    Entry e;
    e.label = label;
    e.stages = stages;
    e.timed_from = timed_from;
    for (const auto& name : stages) {
      if (!host.Find(name)) {
        notes.push_back("skipped '" + label + "': plugin " + name + " not found in " + plugin_dir);
        return std::optional<Entry>();
      }
      SolverOptions so(name);
      auto it = opts.find(name);
      if (it != opts.end())
        for (const auto& [k, v] : it->second) so.Set(k, v);
      auto s = host.Create(name, so, &err);
      if (!s) {
        notes.push_back("skipped '" + label + "': " + err);
        return std::optional<Entry>();
      }
      e.solvers.push_back(std::move(s));
    }
    return std::optional<Entry>(std::move(e));
  };
  const std::map<std::string, std::map<std::string, std::string>> static_ml = {{"ml_refine", {{"motion", "none"}}}};
  std::vector<Entry> entries;
  for (const std::string name : {"closed_form_3pt", "linear_lsq", "penalty_lm", "ipopt_so3"})
    if (auto e = make_entry(name, {name}, 0)) entries.push_back(std::move(*e));
  if (auto e = make_entry("ml_refine (seeded by closed_form_3pt)", {"closed_form_3pt", "ml_refine"}, 1, static_ml))
    entries.push_back(std::move(*e));
  if (auto e = make_entry("closed_form_3pt>ml_refine", {"closed_form_3pt", "ml_refine"}, 0, static_ml))
    entries.push_back(std::move(*e));
  if (auto e = make_entry("ml_refine, automatic derivatives (seeded by closed_form_3pt)", {"closed_form_3pt", "ml_refine"},
                          1, {{"ml_refine", {{"motion", "none"}, {"derivatives", "auto"}}}}))
    entries.push_back(std::move(*e));
  for (const auto& n : notes) std::cerr << "note: " << n << "\n";
  // ml_refine uses analytic derivatives unless asked otherwise.

  json report;
  report["config"] = config_path;
  report["seed"] = seed;
  report["trials_per_sigma"] = trials;
  report["notes"] = notes;
  std::ostringstream md;
  md << "# LPS accuracy evaluation (bench/accuracy)\n\n"
     << "Generated by `lps_accuracy --trials " << trials << " --repeats " << repeats << " --moving-revs "
     << moving_revs << " --seed " << seed << (tracking_revs ? " --tracking-revs " + std::to_string(tracking_revs) : "")
     << "`. Reference calibration and six landmarks (config/lps.yaml), "
     << "poses uniform in the volume x 0.5-3.75, y 0.75-5.5, z 0.4-1.9 m, yaw anywhere, pitch/roll within "
        "+-10 deg. CRB = (J^T J)^-1 sigma^2 at the true pose (lps::PoseCovariance); ratio = RMSE / sqrt(mean "
        "trace of the CRB block). Failure = no pose (any non-OK status) or a pose more than 0.1 m / 1 deg off. "
        "Times: median wall time of Solve() on this machine (single thread, each solver run over all trials in "
        "turn; for 'ml_refine (seeded by closed_form_3pt)' only the ml_refine stage is timed). A pose flagged "
        "HIGH_RESIDUAL counts as a pose.\n\n"
     << "Run: `cmake --build build --target lps_accuracy && build/bin/lps_accuracy --out-dir <dir>` (options: "
        "--trials N per sigma, --repeats N, --moving-revs N, --seed S, --config, --plugin-dir; the ctest "
        "`accuracy_smoke` runs it with --trials 20). ml_refine runs with `motion: none` on the static sets, with "
        "analytic derivatives unless the row says otherwise.\n\n";
  for (const auto& n : notes) md << "- note: " << n << "\n";
  if (!notes.empty()) md << "\n";

  // ---- 1. Monte Carlo ----
  md << "## Monte Carlo over the volume\n\n"
     << "| sigma | solver | pos RMSE (mm) | pos CRB (mm) | pos RMSE/CRB | rot RMSE (deg) | rot RMSE/CRB | failures | "
        "median time (us) |\n|---|---|---|---|---|---|---|---|---|\n";
  json mc = json::array();
  for (double sig_as : {1.0, 2.0, 5.0}) {
    const double sigma = sig_as * kArcsec;
    cal.sigma = sigma;
    std::mt19937_64 rng(seed + static_cast<uint64_t>(sig_as * 1000));
    std::vector<std::vector<Trial>> res(entries.size());
    struct Case {
      Pose truth;
      std::vector<Observation> obs;
      Mat6 crb;
      bool crb_ok;
    };
    std::vector<Case> cases_mc;
    cases_mc.reserve(trials);
    for (int k = 0; k < trials; ++k) {
      Case c;
      c.truth = RandomPose(rng);
      c.obs = Noisy(cal, map, c.truth, sigma, rng);
      c.crb = Crb(cal, c.truth, c.obs, sigma, &c.crb_ok);
      cases_mc.push_back(std::move(c));
    }
    // One solver at a time over all trials, so that each runs with warm caches.
    for (size_t i = 0; i < entries.size(); ++i) {
      SolveResult r;
      r.message.reserve(256);
      for (const Case& c : cases_mc) {
        SolveInput in;
        in.calib = &cal;
        in.landmarks = &map;
        in.obs = c.obs.data();
        in.num_obs = static_cast<int>(c.obs.size());
        in.omega = cal.omega;
        Trial t;
        const SolveStatus s = RunEntry(entries[i], in, &r, &t.ns);
        const double ep = (r.pose.T - c.truth.T).norm();
        const double er = RotationDistance(r.pose.C, c.truth.C);
        t.ok = HasPose(s) && c.crb_ok && ep < 0.1 && er < kDeg;
        t.e_pos2 = ep * ep;
        t.e_rot2 = er * er;
        t.crb_pos = c.crb.topLeftCorner<3, 3>().trace();
        t.crb_rot = c.crb.bottomRightCorner<3, 3>().trace();
        res[i].push_back(t);
      }
    }
    for (size_t i = 0; i < entries.size(); ++i) {
      double sp = 0, sr = 0, cp = 0, cr = 0;
      int n = 0, fail = 0;
      std::vector<double> ns;
      for (const auto& t : res[i]) {
        ns.push_back(t.ns);
        if (!t.ok) {
          ++fail;
          continue;
        }
        sp += t.e_pos2, sr += t.e_rot2, cp += t.crb_pos, cr += t.crb_rot;
        ++n;
      }
      const double prm = n ? std::sqrt(sp / n) : NAN, rrm = n ? std::sqrt(sr / n) : NAN;
      const double pc = n ? std::sqrt(cp / n) : NAN, rc = n ? std::sqrt(cr / n) : NAN;
      const double fr = static_cast<double>(fail) / trials;
      const double med = Median(ns) * 1e-3;
      mc.push_back({{"sigma_arcsec", sig_as},
                    {"solver", entries[i].label},
                    {"pos_rmse_mm", prm * 1e3},
                    {"pos_crb_mm", pc * 1e3},
                    {"pos_ratio", prm / pc},
                    {"rot_rmse_deg", rrm / kDeg},
                    {"rot_crb_deg", rc / kDeg},
                    {"rot_ratio", rrm / rc},
                    {"failure_rate", fr},
                    {"median_us", med}});
      md << "| " << sig_as << "\" | " << entries[i].label << " | " << Fmt("%.4f", prm * 1e3) << " | "
         << Fmt("%.4f", pc * 1e3) << " | " << Fmt("%.3f", prm / pc) << " | " << Fmt("%.5f", rrm / kDeg) << " | "
         << Fmt("%.3f", rrm / rc) << " | " << Fmt("%.2f%%", 100 * fr) << " | " << Fmt("%.1f", med) << " |\n";
    }
    std::cerr << "monte carlo sigma " << sig_as << "\" done\n";
  }
  report["monte_carlo"] = mc;

  // ---- 2. Repeatability (wMPS paper) ----
  cal.sigma = 2 * kArcsec;
  // A pose in the middle of the volume, facing the landmarks, about 4.5 m away.
  Pose fixed;
  fixed.T = Vec3(2.0, 3.2, 1.0);
  fixed.C = FromEuler({30 * kDeg, 2 * kDeg, 1 * kDeg});
  const std::vector<std::pair<std::string, std::vector<int>>> sets = {
      {"3 landmarks (1, 3, 6)", {1, 3, 6}}, {"4 landmarks (1, 2, 5, 6)", {1, 2, 5, 6}}, {"6 landmarks", {}}};
  md << "\n## Repeatability at one fixed pose (the wMPS paper's experiment)\n\n"
     << repeats << " repeated solves at x = 2.0, y = 3.2, z = 1.0 m, yaw 30, pitch 2, roll 1 deg, sigma = 2\". "
     << "Standard deviation per axis. Paper (real hardware, its own layout, 6 landmarks): x 0.050, y 0.606, z 0.091 "
        "mm; yaw 0.0076, pitch 0.004, roll 0.0015 deg. The CRB row is the bound's per-axis standard deviation "
        "(sqrt of the diagonal; rotations about the fixed N axes, ~ roll/pitch/yaw here).\n\n"
     << "| landmarks | solver | x (mm) | y (mm) | z (mm) | yaw (deg) | pitch (deg) | roll (deg) | failures |\n"
     << "|---|---|---|---|---|---|---|---|---|\n"
     << "| 6 (paper) | wMPS paper, measured | 0.050 | 0.606 | 0.091 | 0.0076 | 0.004 | 0.0015 | |\n";
  json rep = json::array();
  for (const auto& [set_name, ids] : sets) {
    std::mt19937_64 rng(seed + 77);
    std::vector<std::vector<std::array<double, 6>>> vals(entries.size());
    std::vector<int> fails(entries.size(), 0);
    std::vector<Observation> obs;
    for (int k = 0; k < repeats; ++k) {
      obs = Noisy(cal, map, fixed, cal.sigma, rng, ids);
      SolveInput in;
      in.calib = &cal;
      in.landmarks = &map;
      in.obs = obs.data();
      in.num_obs = static_cast<int>(obs.size());
      in.omega = cal.omega;
      for (size_t i = 0; i < entries.size(); ++i) {
        SolveResult r;
        double ns;
        // Three receivers admit several exact poses: a tracking prior (here
        // the fixed pose itself) picks the root, as in a running system.
        const SolveStatus s = RunEntry(entries[i], in, &r, &ns, ids.size() == 3 ? &fixed : nullptr);
        if (!HasPose(s) || (r.pose.T - fixed.T).norm() > 0.1) {
          ++fails[i];
          continue;
        }
        const EulerAngles e = ToEuler(r.pose.C);
        vals[i].push_back({r.pose.T.x(), r.pose.T.y(), r.pose.T.z(), e.yaw, e.pitch, e.roll});
      }
    }
    bool cok;
    const Mat6 crb = Crb(cal, fixed, obs, cal.sigma, &cok);
    if (cok) {
      md << "| " << set_name << " | CRB | " << Fmt("%.4f", 1e3 * std::sqrt(crb(0, 0))) << " | "
         << Fmt("%.4f", 1e3 * std::sqrt(crb(1, 1))) << " | " << Fmt("%.4f", 1e3 * std::sqrt(crb(2, 2))) << " | "
         << Fmt("%.5f", std::sqrt(crb(5, 5)) / kDeg) << " | " << Fmt("%.5f", std::sqrt(crb(3, 3)) / kDeg) << " | "
         << Fmt("%.5f", std::sqrt(crb(4, 4)) / kDeg) << " | |\n";
    }
    for (size_t i = 0; i < entries.size(); ++i) {
      std::array<double, 6> sd{};
      const size_t n = vals[i].size();
      if (n >= 2) {
        for (int a = 0; a < 6; ++a) {
          double mu = 0;
          for (const auto& v : vals[i]) mu += v[a];
          mu /= n;
          double ss = 0;
          for (const auto& v : vals[i]) ss += (v[a] - mu) * (v[a] - mu);
          sd[a] = std::sqrt(ss / (n - 1));
        }
      }
      rep.push_back({{"landmarks", set_name},
                     {"solver", entries[i].label},
                     {"std_x_mm", sd[0] * 1e3},
                     {"std_y_mm", sd[1] * 1e3},
                     {"std_z_mm", sd[2] * 1e3},
                     {"std_yaw_deg", sd[3] / kDeg},
                     {"std_pitch_deg", sd[4] / kDeg},
                     {"std_roll_deg", sd[5] / kDeg},
                     {"failures", fails[i]}});
      md << "| " << set_name << " | " << entries[i].label << " | ";
      if (n >= 2) {
        md << Fmt("%.4f", sd[0] * 1e3) << " | " << Fmt("%.4f", sd[1] * 1e3) << " | " << Fmt("%.4f", sd[2] * 1e3)
           << " | " << Fmt("%.5f", sd[3] / kDeg) << " | " << Fmt("%.5f", sd[4] / kDeg) << " | "
           << Fmt("%.5f", sd[5] / kDeg);
      } else {
        md << "- | - | - | - | - | -";
      }
      md << " | " << fails[i] << "/" << repeats << " |\n";
    }
  }
  report["repeatability"] = rep;
  report["repeatability_paper"] = {{"std_x_mm", 0.050},       {"std_y_mm", 0.606},       {"std_z_mm", 0.091},
                                   {"std_yaw_deg", 0.0076},   {"std_pitch_deg", 0.004},  {"std_roll_deg", 0.0015}};
  std::cerr << "repeatability done\n";

  // ---- 3. Moving transmitter ----
  cal.sigma = 2 * kArcsec;
  CircleWeave path;
  path.weave = 12 * kDeg;  // yaw rate 0.133 + 0.22 = up to 0.35 rad/s (20 deg/s)
  SimOptions so;
  so.sigma = cal.sigma;
  so.seed = seed + 5;
  Simulator sim(cal, map, so);
  const auto run = sim.Run([&](double t) { return path(t); }, moving_revs);
  const double period = cal.PeriodSeconds();
  const int warmup = 10;
  struct MovingCase {
    std::string label;
    std::string motion;  // "" = frozen single solver via entry, else ml_refine motion through a Pipeline
    bool true_twist = false;
    Entry* entry = nullptr;
  };
  std::vector<MovingCase> cases;
  for (auto& e : entries)
    if (e.label.rfind("ml_refine", 0) != 0) cases.push_back({e.label + " (frozen pose)", "", false, &e});
  const bool have_ml = host.Find("ml_refine") && host.Find("closed_form_3pt");
  if (have_ml) {
    cases.push_back({"closed_form_3pt>ml_refine, motion: history (pipeline twist)", "history", false, nullptr});
    cases.push_back({"closed_form_3pt>ml_refine, motion: joint (yaw rate estimated)", "joint", false, nullptr});
    cases.push_back({"ml_refine with the true mean twist of the revolution (gyro + odometry input)", "history", true,
                     nullptr});
  }
  md << "\n## Moving transmitter\n\n"
     << "Simulated (lps::Simulator, every hit at the pose of its own instant): circle of radius 1.5 m about "
        "(2.2, 3.2, 1.2) at 0.2 m/s, heading along the tangent with a +-12 deg weave of period 6 s (yaw rate up "
        "to 0.35 rad/s = 20 deg/s), pitch 1 deg, roll 0.5 deg, sigma = 2\", "
     << moving_revs << " consecutive revolutions, statistics after " << warmup
     << " revolutions of tracking. Chains run through lps::Pipeline (tracking on; the closed-form seed's residual "
        "gate opened to 0.2 rad because a frozen pose does not fit moving data). Bounds: static-model CRB "
        "(pose, true twist known) and joint-model CRB (pose + yaw rate from the one revolution).\n\n"
     << "| solver | pos RMSE (mm) | / static CRB | / joint CRB | worst (mm) | poses > 1 cm | failures |\n"
     << "|---|---|---|---|---|---|---|\n";
  json mv = json::array();
  for (auto& c : cases) {
    std::unique_ptr<Pipeline> pipe;
    std::unique_ptr<Solver> ml;
    if (!c.entry && !c.true_twist) {
      Config pc = cfg;
      TransmitterConfig& tx = pc.transmitters.at(0);
      tx.calib = cal;
      tx.chain = {"closed_form_3pt", "ml_refine"};
      SolverOptions mo("ml_refine");
      mo.Set("motion", c.motion);
      tx.solver_options["ml_refine"] = mo;
      SolverOptions co("closed_form_3pt");
      co.Set("max_residual_rad", "0.2");
      tx.solver_options["closed_form_3pt"] = co;
      pipe = Pipeline::Create(host, tx, pc, &err);
      if (!pipe) {
        notes.push_back("moving: " + err);
        continue;
      }
    }
    if (c.true_twist) {
      SolverOptions mo("ml_refine");
      mo.Set("motion", "history");
      ml = host.Create("ml_refine", mo, &err);
    }
    double se = 0, bs = 0, bj = 0, worst = 0;
    int used = 0, fails = 0, over = 0;
    Pose last;
    bool have_last = false;
    for (size_t k = 0; k < run.size(); ++k) {
      std::vector<Observation> obs;
      for (const auto& h : run[k].hits) {
        Observation o;
        o.receiver_id = h.receiver_id;
        o.landmark = map.Find(h.receiver_id)->p;
        std::string e;
        TimingToAngles(h, cal.omega, &o.theta[0], &o.theta[1], &e);
        obs.push_back(o);
      }
      const double t = k * period;
      // Twist at the strobe (for the bounds) and the mean twist over the
      // revolution (the gyro/odometry input: a rate integrated over the
      // revolution; the constant-twist model cannot follow the weave's yaw
      // acceleration within a revolution, the mean rate fits it best).
      const double hstep = 1e-4;
      const Pose pa = path(t - hstep), pb = path(t + hstep);
      Twist tw;
      tw.v = (pb.T - pa.T) / (2 * hstep);
      tw.w = so3::Log(pb.C * pa.C.transpose()) / (2 * hstep);
      const Pose p0 = path(t), p1 = path(t + period);
      Twist mean_tw;
      mean_tw.v = (p1.T - p0.T) / period;
      mean_tw.w = so3::Log(p1.C * p0.C.transpose()) / period;
      SolveInput in;
      in.calib = &cal;
      in.landmarks = &map;
      in.obs = obs.data();
      in.num_obs = static_cast<int>(obs.size());
      in.omega = cal.omega;
      SolveResult r;
      SolveStatus s;
      if (pipe) {
        s = pipe->Solve(obs.data(), in.num_obs, cal.omega, t, &r, nullptr);
      } else if (ml) {
        // Seeded by the previous revolution's pose propagated with the true twist (tracking).
        const Pose seedp = have_last ? Propagate(last, mean_tw, period) : run[k].truth;
        in.prior = &seedp;
        in.twist = &mean_tw;
        s = ml->Solve(in, &r);
      } else {
        double ns;
        s = RunEntry(*c.entry, in, &r, &ns);
      }
      if (HasPose(s)) {
        last = r.pose;
        have_last = true;
      }
      if (static_cast<int>(k) < warmup) continue;
      if (!HasPose(s)) {
        ++fails;
        continue;
      }
      const double e = (r.pose.T - run[k].truth.T).norm();
      se += e * e;
      worst = std::max(worst, e);
      over += e > 0.01;
      bs += MovingBound(cal, run[k].truth, tw, obs, cal.omega, false);
      bj += MovingBound(cal, run[k].truth, tw, obs, cal.omega, true);
      ++used;
    }
    const double rm = used ? std::sqrt(se / used) : NAN;
    const double cs = used ? std::sqrt(bs / used) : NAN, cj = used ? std::sqrt(bj / used) : NAN;
    mv.push_back({{"solver", c.label},
                  {"pos_rmse_mm", rm * 1e3},
                  {"static_crb_mm", cs * 1e3},
                  {"joint_crb_mm", cj * 1e3},
                  {"ratio_static", rm / cs},
                  {"ratio_joint", rm / cj},
                  {"worst_mm", worst * 1e3},
                  {"over_1cm", over},
                  {"failures", fails},
                  {"revolutions", used + fails}});
    md << "| " << c.label << " | " << Fmt("%.3f", rm * 1e3) << " | " << Fmt("%.2f", rm / cs) << " | "
       << Fmt("%.2f", rm / cj) << " | " << Fmt("%.3f", worst * 1e3) << " | " << over << " | " << fails << "/"
       << (used + fails) << " |\n";
  }
  report["moving"] = mv;
  std::cerr << "moving done\n";
  md << "\nA gyro (yaw-rate input) removes the yaw rate from the unknowns: compare the last row (true twist) "
        "with the joint row; the static-model CRB is what a perfect rate input allows, the joint CRB what one "
        "revolution alone allows.\n";

  // ---- 4. Tracking ----
  {
    md << "\n## Tracking: continuous motion through the default pipeline\n\n"
       << "The configuration's Pipeline (estimator `"
       << (cfg.tracking.estimator == TrackingOptions::Estimator::kTracker ? "tracker" : "chain")
       << "`, seeded by the chain `";
    std::string chain_name;
    for (size_t i = 0; i < tx0.chain.size(); ++i) chain_name += (i ? ">" : "") + tx0.chain[i];
    md << chain_name << "`, tracking as configured), built through PluginHost as the node builds it, over each "
       << "motion scenario of lps/motion_scenarios.h (lps::EvaluateTracking): revolutions back to back at 30 Hz, "
          "every hit at its own instant, sigma = 2\", fixed seeds per scenario, statistics after a 1 s warm-up "
          "(events included). ratio = RMSE of the OK poses / sqrt(mean trace of the static single-revolution "
          "CRLB block at the true pose, receivers seen); in brackets the same per revolution, sqrt(mean(|e|^2 / "
          "trace)), which poor-geometry revolutions (receivers blocked) do not dominate. NEES over (x, y, z, rx, ry, rz) with the reported "
          "covariance, rotation error Log(C_est C_true^T) about the fixed N axes (ideal mean 6); gate = OK poses "
          "with NEES > 22.458 (chi^2 6 dof, 99.9 %); OK = status OK among the scored revolutions; wrong = OK "
          "poses off by > 1 cm or > 0.01 rad; noise-free = RMS position error (mm) of the OK poses of the same "
          "run with sigma = 0 and no outliers; first OK = revolutions from the event (start, or gap end / jump / "
          "cold start) to the first OK pose. The tracking acceptance bounds are ratio <= 1.5 (1.1 at rest; tests/track_eval_test.cpp asserts both ratios), NEES in [4.5, 8], "
          "gate <= 1 %, 0 wrong, OK >= 98 % (95 % dirty), noise-free <= 0.05 mm, first OK within 3. Hits across the "
          "strobe are simulated (a hit belongs to the latest strobe before it): turning anticlockwise a plane "
          "now and then hits a receiver twice in one revolution, which is then reported twice (turn_90 has 30 of its 360 "
          "revolutions so, circle_1.0 26 of 600): the tracker uses each hit at its own instant, while the "
          "single-revolution chain (estimator: chain) rejects such a revolution (INVALID_INPUT, duplicate receiver). (The sections above simulate without it: SimOptions::hits_across_strobe off.)\n\n"
       << "| class | motion | revs | pos ratio | rot ratio | mean NEES | gate % | OK % | wrong | worst (mm) | "
          "noise-free (mm) | first OK (start; events) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    json tr = json::array();
    for (const auto& name : tracking_scenarios) {
      MotionScenario sc;
      if (!MakeMotionScenario(name, &sc, &err)) {
        std::cerr << "error: --tracking-scenarios: " << err << "\n";
        return 2;
      }
      TrackEvalOptions to;
      to.revolutions = tracking_revs;
      TrackEvalResult r;
      if (!EvaluateTracking(host, cfg, sc, to, &r, &err)) {
        notes.push_back("tracking " + name + ": " + err);
        md << "| " << name << " | " << sc.description << " | failed: " << err << " |\n";
        continue;
      }
      std::string ev = std::to_string(r.first_ok);
      json jev = json::array();
      for (const auto& e : r.events) {
        ev += std::string("; ") + ToString(e.type) + " " + std::to_string(e.first_ok) + (e.first_ok_wrong ? " (wrong)" : "");
        jev.push_back({{"type", ToString(e.type)}, {"t_s", e.t_s}, {"first_ok", e.first_ok},
                       {"first_ok_wrong", e.first_ok_wrong}, {"first_ok_error_mm", e.first_ok_error_m * 1e3}});
      }
      md << "| " << name << " | " << sc.description << " | " << r.revolutions << " | " << Fmt("%.2f", r.pos_ratio)
         << " (" << Fmt("%.2f", r.pos_ratio_per_rev) << ") | " << Fmt("%.2f", r.rot_ratio) << " ("
         << Fmt("%.2f", r.rot_ratio_per_rev) << ") | " << Fmt("%.1f", r.mean_nees) << " | "
         << Fmt("%.1f", 100 * r.gate_fraction) << " | " << Fmt("%.1f", 100 * r.ok_fraction) << " | " << r.wrong
         << " of " << r.ok << " | " << Fmt("%.1f", r.worst_pos_m * 1e3) << " | "
         << (r.noise_free_pos_rms_mm >= 0 ? Fmt("%.3f", r.noise_free_pos_rms_mm) : std::string("-")) << " | " << ev
         << " |\n";
      tr.push_back({{"class", name},
                    {"chain", r.chain},
                    {"revolutions", r.revolutions},
                    {"scored", r.scored},
                    {"pos_ratio", r.pos_ratio},
                    {"rot_ratio", r.rot_ratio},
                    {"pos_ratio_per_rev", r.pos_ratio_per_rev},
                    {"rot_ratio_per_rev", r.rot_ratio_per_rev},
                    {"pos_rmse_mm", r.pos_rmse_m * 1e3},
                    {"pos_crb_mm", r.pos_crb_m * 1e3},
                    {"mean_nees", r.mean_nees},
                    {"gate_fraction", r.gate_fraction},
                    {"ok_fraction", r.ok_fraction},
                    {"flagged", r.with_pose_not_ok},
                    {"wrong", r.wrong},
                    {"worst_mm", r.worst_pos_m * 1e3},
                    {"noise_free_mm", r.noise_free_pos_rms_mm},
                    {"first_ok", r.first_ok},
                    {"events", jev}});
      std::cerr << "tracking " << name << " done\n";
    }
    report["tracking"] = tr;
    // ---- 4b. What angular-rate input buys ----
    md << "\n### With a gyro (angular-rate input)\n\nThe same scenarios and seeds with a body-frame gyro at 200 Hz "
          "(lps::SimulateGyro: the trajectory's exact rate, white noise 0.002 rad/s per sample and axis, no bias; "
          "tracking.tracker.gyro_sigma 0.002), against the rows above without it. A gyro bias the tracker does not "
          "know is not averaged out: docs/tracking.md gives the measured limit.\n\n"
       << "| class | pos ratio (without) | rot ratio (without) | mean NEES | gate % | OK % | wrong | noise-free (mm) |\n"
          "|---|---|---|---|---|---|---|---|\n";
    json trg = json::array();
    for (size_t i = 0; i < tracking_scenarios.size() && i < tr.size(); ++i) {
      MotionScenario sc;
      if (!MakeMotionScenario(tracking_scenarios[i], &sc, &err)) continue;
      TrackEvalOptions to;
      to.revolutions = tracking_revs;
      to.gyro_rate_hz = 200;
      to.gyro_sigma = 0.002;
      Config gcfg = cfg;
      gcfg.tracking.tracker.gyro_sigma = 0.002;
      TrackEvalResult r;
      if (!EvaluateTracking(host, gcfg, sc, to, &r, &err)) {
        notes.push_back("tracking with gyro " + tracking_scenarios[i] + ": " + err);
        continue;
      }
      const json& w = tr[i];
      md << "| " << tracking_scenarios[i] << " | " << Fmt("%.2f", r.pos_ratio_per_rev) << " ("
         << Fmt("%.2f", w["pos_ratio_per_rev"].get<double>()) << ") | " << Fmt("%.2f", r.rot_ratio_per_rev) << " ("
         << Fmt("%.2f", w["rot_ratio_per_rev"].get<double>()) << ") | " << Fmt("%.1f", r.mean_nees) << " | "
         << Fmt("%.1f", 100 * r.gate_fraction) << " | " << Fmt("%.1f", 100 * r.ok_fraction) << " | " << r.wrong
         << " of " << r.ok << " | "
         << (r.noise_free_pos_rms_mm >= 0 ? Fmt("%.3f", r.noise_free_pos_rms_mm) : std::string("-")) << " |\n";
      trg.push_back({{"class", tracking_scenarios[i]},
                     {"pos_ratio_per_rev", r.pos_ratio_per_rev},
                     {"rot_ratio_per_rev", r.rot_ratio_per_rev},
                     {"mean_nees", r.mean_nees},
                     {"gate_fraction", r.gate_fraction},
                     {"ok_fraction", r.ok_fraction},
                     {"wrong", r.wrong},
                     {"noise_free_mm", r.noise_free_pos_rms_mm}});
    }
    report["tracking_gyro"] = trg;
    md << "\nRegenerated with the whole report (the command at the top; `--tracking-scenarios NAME ...` and "
          "`--tracking-revs N` select and shorten). The error plot of one class with its reported +-3 sigma band: "
          "`build/bin/lps_track_plot --scenario circle_0.5 --out bench/plot/track_error_circle_0.5.png`.\n";
  }

  std::filesystem::create_directories(out_dir);
  std::ofstream(out_dir + "/report.md") << md.str();
  std::ofstream(out_dir + "/report.json") << report.dump(2) << "\n";
  std::cout << md.str();
  std::cerr << "wrote " << out_dir << "/report.md and report.json\n";
  return 0;
}
