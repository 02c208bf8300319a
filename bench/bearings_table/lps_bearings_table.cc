// lps_bearings_table: reproduction of Table I of the bearings paper
// (Shimshoni, "On Mobile Robot Localization From Landmark Bearings", IEEE
// Trans. Robot. Autom. 2002, §III-A).
//
// Setup (the paper's): landmarks within a circle of radius 100, robot at
// (4, 4), bearing noise N(0, sigma = 5 deg), 500 experiments that differ only
// in the noise. The paper does not give the landmark count or layout; ours are
// seeded and documented: n landmarks uniform in the disc (std::mt19937_64 with
// the layout seed, radius 100 sqrt(u), angle 2 pi u), heading 0.
//
// For every layout and method (initial, bounded, scaled, weighted, nonlinear)
// it reports the mean position, the sample variance in x and y, the time per
// experiment, the speed ratio weighted / nonlinear, and the histogram of the
// number of SVDs the weighted variant used (criterion: every weight 1/d_i
// changes by less than --weight-tol relative between consecutive solves). It
// also times the bearing_svd solver class through the LPS sensor model (wMPS
// reference layout, 6 receivers, height known). Markdown + JSON to --out-dir.
#include <lps/config.h>
#include <lps/simulator.h>

#include "bearing_nonlinear.h"
#include "bearing_svd.h"
#include "bearing_svd_core.h"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

using lps::bearing::CoreOptions;
using lps::bearing::CoreResult;
using lps::bearing::CoreStatus;
using lps::bearing::PlanarPose;
using lps::bearing::Variant;
using Eigen::Vector2d;
using Clock = std::chrono::steady_clock;

volatile double g_sink = 0;  // keeps timed results alive

struct Args {
  int experiments = 500;
  int histogram_experiments = 10000;
  std::vector<int> landmarks{5, 10};
  uint64_t seed = 1;
  double sigma_deg = 5.0;
  double radius = 100.0;
  double robot_x = 4.0, robot_y = 4.0, heading = 0.0;
  double weight_tol = 1e-3;
  std::string out_dir = ".";
};

struct MethodStats {
  std::string name;
  double mx = 0, my = 0, vx = 0, vy = 0;
  double rmse = 0;        // sqrt(mean squared position error from the truth)
  double time_s = 0;      // per experiment
  int failures = 0;       // non-OK status (excluded from the statistics)
  int far = 0;            // estimates more than 50 from the truth (outliers)
};

MethodStats Summarise(const std::string& name, const std::vector<Vector2d>& p, const Vector2d& truth, int failures,
                      double time_s) {
  MethodStats s;
  s.name = name;
  s.failures = failures;
  s.time_s = time_s;
  const double n = static_cast<double>(p.size());
  for (const auto& q : p) s.mx += q.x() / n, s.my += q.y() / n;
  double se = 0;
  for (const auto& q : p) {
    s.vx += (q.x() - s.mx) * (q.x() - s.mx);
    s.vy += (q.y() - s.my) * (q.y() - s.my);
    se += (q - truth).squaredNorm();
    s.far += (q - truth).norm() > 50;
  }
  s.vx /= n - 1;
  s.vy /= n - 1;
  s.rmse = std::sqrt(se / n);
  return s;
}

// Times `fn(e)` over all experiments, repeated until at least 50 ms, per experiment.
template <typename F>
double TimePerExperiment(int experiments, F&& fn) {
  int reps = 0;
  const auto t0 = Clock::now();
  double elapsed = 0;
  do {
    for (int e = 0; e < experiments; ++e) fn(e);
    ++reps;
    elapsed = std::chrono::duration<double>(Clock::now() - t0).count();
  } while (elapsed < 0.05);
  return elapsed / (static_cast<double>(reps) * experiments);
}

struct LayoutReport {
  int n = 0;
  uint64_t seed = 0;
  std::vector<Vector2d> landmarks;
  std::vector<MethodStats> methods;  // initial, bounded, scaled, weighted, nonlinear (from truth), nonlinear (from weighted)
  double speed_ratio = 0;             // time weighted / time nonlinear-from-weighted
  std::vector<std::pair<double, std::vector<int>>> histograms;  // tol -> counts by number of SVDs
  int histogram_experiments = 0;
  int nonlinear_disagree = 0;  // experiments where the two Ceres starts ended > 1e-3 apart
};

LayoutReport RunLayout(const Args& a, int n, uint64_t layout_seed) {
  LayoutReport rep;
  rep.n = n;
  rep.seed = layout_seed;
  std::mt19937_64 lrng(layout_seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < n; ++i) {
    const double r = a.radius * std::sqrt(u(lrng)), t = 2 * lps::kPi * u(lrng);
    rep.landmarks.emplace_back(r * std::cos(t), r * std::sin(t));
  }
  const Vector2d* L = rep.landmarks.data();
  PlanarPose truth;
  truth.x = a.robot_x;
  truth.y = a.robot_y;
  truth.theta = a.heading;
  const double sigma = a.sigma_deg * lps::kDeg;
  const std::vector<double> sig(n, sigma);

  // Bearings of every experiment (noise only differs).
  std::mt19937_64 rng(a.seed * 1000003 + layout_seed);
  std::normal_distribution<double> noise(0.0, sigma);
  auto draw = [&](int count) {
    std::vector<double> b(static_cast<size_t>(count) * n);
    for (int e = 0; e < count; ++e)
      for (int i = 0; i < n; ++i) b[static_cast<size_t>(e) * n + i] = lps::bearing::PredictBearing(truth, L[i]) + noise(rng);
    return b;
  };
  const std::vector<double> B = draw(a.experiments);
  const Vector2d tv(truth.x, truth.y);

  const Variant variants[4] = {Variant::kInitial, Variant::kBounded, Variant::kScaled, Variant::kWeighted};
  std::vector<PlanarPose> weighted_pose(a.experiments);
  for (Variant v : variants) {
    CoreOptions o;
    o.variant = v;
    o.weight_tol = a.weight_tol;
    // The paper's algorithms as such: no extra degeneracy solve for initial / bounded
    // (the layouts are far from the ambiguity circle; scaled / weighted check it for free).
    o.check_degeneracy = false;
    std::vector<Vector2d> est;
    int fail = 0;
    for (int e = 0; e < a.experiments; ++e) {
      CoreResult r;
      if (lps::bearing::SolvePlanar(L, &B[static_cast<size_t>(e) * n], sig.data(), n, o, &r) != CoreStatus::kOk) {
        ++fail;
        continue;
      }
      est.emplace_back(r.pose.x, r.pose.y);
      if (v == Variant::kWeighted) weighted_pose[e] = r.pose;
    }
    const double t = TimePerExperiment(a.experiments, [&](int e) {
      CoreResult r;
      lps::bearing::SolvePlanar(L, &B[static_cast<size_t>(e) * n], sig.data(), n, o, &r);
      g_sink = g_sink + r.pose.x;
    });
    rep.methods.push_back(Summarise(lps::bearing::ToString(v), est, tv, fail, t));
  }
  // Nonlinear: from the truth (the optimum's statistics) and from weighted (as a user would run it).
  std::vector<Vector2d> nl_est[2];
  for (int start = 0; start < 2; ++start) {
    int fail = 0;
    const auto t0 = Clock::now();
    for (int e = 0; e < a.experiments; ++e) {
      const auto r = lps::bearing::SolveNonlinear(L, &B[static_cast<size_t>(e) * n], sig.data(), n,
                                                  start == 0 ? truth : weighted_pose[e]);
      if (!r.converged) ++fail;
      nl_est[start].emplace_back(r.pose.x, r.pose.y);
    }
    const double t = std::chrono::duration<double>(Clock::now() - t0).count() / a.experiments;
    rep.methods.push_back(Summarise(start == 0 ? "nonlinear (Ceres, from truth)" : "nonlinear (Ceres, from weighted)",
                                    nl_est[start], tv, fail, t));
  }
  for (int e = 0; e < a.experiments; ++e) rep.nonlinear_disagree += (nl_est[0][e] - nl_est[1][e]).norm() > 1e-3;
  rep.speed_ratio = rep.methods[3].time_s / rep.methods[5].time_s;

  // Convergence histogram of weighted over more experiments.
  rep.histogram_experiments = a.histogram_experiments;
  const std::vector<double> H = draw(a.histogram_experiments);
  for (double tol : {1e-2, a.weight_tol, 1e-6}) {
    std::vector<int> counts(12, 0);
    CoreOptions o;
    o.variant = Variant::kWeighted;
    o.weight_tol = tol;
    o.max_svds = 11;
    for (int e = 0; e < a.histogram_experiments; ++e) {
      CoreResult r;
      lps::bearing::SolvePlanar(L, &H[static_cast<size_t>(e) * n], sig.data(), n, o, &r);
      counts[std::min(r.svds, 11)]++;
    }
    rep.histograms.emplace_back(tol, counts);
  }
  return rep;
}

struct PluginTiming {
  double core_ns = 0;    // SolvePlanar weighted, 6 bearings (reference layout azimuths)
  double solver_ns = 0;  // BearingSvd::Solve, 6 receivers, height known
  int receivers = 0;
  double mean_svds = 0;
};

PluginTiming TimePlugin() {
  PluginTiming pt;
  lps::Config cfg = lps::LoadConfig(std::string(LPS_SOURCE_DIR) + "/config/lps.yaml");
  lps::TransmitterCalibration cal = cfg.transmitters.at(0).calib;
  cal.height = 1.2;
  lps::Pose pose;
  pose.C = lps::FromEuler({0.7, 0, 0});
  pose.T = lps::Vec3(2.0, 3.2, 1.2);
  // Noisy hits (2 arcsec) so the weighted iteration does real work.
  lps::SimOptions so;
  so.sigma = cal.sigma;
  so.freeze_pose = true;
  std::vector<lps::Observation> obs;
  for (const auto& h : lps::ExactHits(cal, cfg.landmarks, pose)) {
    lps::Observation o;
    o.receiver_id = h.receiver_id;
    o.landmark = h.landmark;
    o.theta[0] = h.theta[0];
    o.theta[1] = h.theta[1];
    obs.push_back(o);
  }
  std::mt19937_64 rng(4);
  std::normal_distribution<double> nd(0.0, cal.sigma);
  for (auto& o : obs)
    for (double& t : o.theta) t = lps::WrapTwoPi(t + nd(rng));
  pt.receivers = static_cast<int>(obs.size());
  lps::SolveInput in;
  in.calib = &cal;
  in.landmarks = &cfg.landmarks;
  in.obs = obs.data();
  in.num_obs = pt.receivers;
  in.omega = cal.omega;
  lps::BearingSvd solver{lps::BearingSvd::Options()};
  lps::SolveResult r;
  r.message.reserve(256);
  solver.Solve(in, &r);
  pt.mean_svds = r.iterations;
  const int reps = 200000;
  auto t0 = Clock::now();
  for (int k = 0; k < reps; ++k) {
    solver.Solve(in, &r);
    g_sink = g_sink + r.pose.T.x();
  }
  pt.solver_ns = std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / reps;
  // Core only, on the azimuths of that pose.
  std::vector<Vector2d> L;
  std::vector<double> b, s(obs.size(), 1e-5);
  PlanarPose pp{pose.T.x(), pose.T.y(), 0.7};
  pp.theta = std::atan2(pose.C(1, 0), pose.C(0, 0));
  for (const auto& o : obs) {
    L.emplace_back(o.landmark.head<2>());
    b.push_back(lps::bearing::PredictBearing(pp, L.back()) + nd(rng) * 0.5);
  }
  CoreOptions co;
  t0 = Clock::now();
  for (int k = 0; k < reps; ++k) {
    CoreResult cr;
    lps::bearing::SolvePlanar(L.data(), b.data(), s.data(), static_cast<int>(L.size()), co, &cr);
    g_sink = g_sink + cr.pose.x;
  }
  pt.core_ns = std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / reps;
  return pt;
}

struct PaperRow {
  const char* name;
  double mx, my, vx, vy, t;
};
constexpr PaperRow kPaper[5] = {
    {"initial", 18.04, 35.108, 14733, 12844, 0.0084476},
    {"bounded", 20.594, -1.7789, 355, 639.2, 0.0065014},
    {"scaled", 4.3223, 3.8965, 7.6949, 6.6746, 0.0070153},
    {"weighted", 3.9996, 3.9624, 2.7276, 0.70346, 0.011813},
    {"nonlinear", 3.9307, 3.9347, 2.7204, 0.7094, 1.4277},
};

std::string Fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

std::string LoadAverage() {
  std::ifstream f("/proc/loadavg");
  std::string l1, l5, l15;
  f >> l1 >> l5 >> l15;
  return l1 + " " + l5 + " " + l15;
}

std::string Markdown(const Args& a, const std::vector<LayoutReport>& reps, const PluginTiming& pt) {
  std::ostringstream md;
  md << "# Bearings paper, Table I — reproduction (`lps_bearings_table`)\n\n";
  md << "Setup: landmarks uniform in a disc of radius " << a.radius << " centred on the origin, robot at ("
     << a.robot_x << ", " << a.robot_y << ") with heading " << a.heading << " rad, bearing noise N(0, "
     << a.sigma_deg << " deg), " << a.experiments
     << " experiments per layout (noise only differs), noise seed " << a.seed
     << ". Variance = sample variance about the method's own mean (as the paper). Times are per experiment, "
        "one core, Release build; the linear variants are timed over repeated passes (>= 50 ms), Ceres over one "
        "pass including problem construction. Weighted convergence criterion: every row weight 1/d_i changes by "
        "less than "
     << a.weight_tol << " (relative) between consecutive solves. Machine: " << std::thread::hardware_concurrency()
     << " hardware threads, load average " << LoadAverage()
     << " at the end of the run (times scale with the load: the machine is shared).\n\n";
  md << "Paper (Matlab, 2002; layout not given):\n\n| method | mean | variance | time (s) |\n|---|---|---|---|\n";
  for (const auto& p : kPaper)
    md << "| " << p.name << " | (" << p.mx << ", " << p.my << ") | (" << p.vx << ", " << p.vy << ") | " << p.t
       << " |\n";
  md << "\nPaper: weighted / nonlinear time ratio " << Fmt("%.4f", kPaper[3].t / kPaper[4].t)
     << "; SVD count of weighted over 10 000 experiments: 2 in 92%, 3 in 8%, 4 once.\n\n";
  for (const auto& r : reps) {
    md << "## " << r.n << " landmarks (layout seed " << r.seed << ")\n\nLandmarks:";
    for (const auto& l : r.landmarks) md << " (" << Fmt("%.2f", l.x()) << ", " << Fmt("%.2f", l.y()) << ")";
    md << "\n\n| method | mean | variance (x, y) | RMSE | > 50 off | time / experiment | failures |\n"
          "|---|---|---|---|---|---|---|\n";
    for (const auto& m : r.methods)
      md << "| " << m.name << " | (" << Fmt("%.4f", m.mx) << ", " << Fmt("%.4f", m.my) << ") | ("
         << Fmt("%.5g", m.vx) << ", " << Fmt("%.5g", m.vy) << ") | " << Fmt("%.4g", m.rmse) << " | " << m.far
         << " | " << Fmt("%.3g", m.time_s * 1e6) << " µs | " << m.failures << " |\n";
    const auto& w = r.methods[3];
    const auto& nl = r.methods[4];
    md << "\n- weighted / nonlinear variance: x " << Fmt("%.4f", w.vx / nl.vx) << ", y " << Fmt("%.4f", w.vy / nl.vy)
       << " (paper: " << Fmt("%.4f", kPaper[3].vx / kPaper[4].vx) << ", " << Fmt("%.4f", kPaper[3].vy / kPaper[4].vy)
       << ")\n";
    md << "- initial / weighted total variance: " << Fmt("%.4g", (r.methods[0].vx + r.methods[0].vy) / (w.vx + w.vy))
       << " (paper: " << Fmt("%.4g", (kPaper[0].vx + kPaper[0].vy) / (kPaper[3].vx + kPaper[3].vy)) << ")\n";
    md << "- initial / scaled, bounded / scaled total variance: "
       << Fmt("%.4g", (r.methods[0].vx + r.methods[0].vy) / (r.methods[2].vx + r.methods[2].vy)) << ", "
       << Fmt("%.4g", (r.methods[1].vx + r.methods[1].vy) / (r.methods[2].vx + r.methods[2].vy)) << "\n";
    md << "- speed ratio weighted / nonlinear (Ceres from weighted): " << Fmt("%.5f", r.speed_ratio) << " (1 : "
       << Fmt("%.0f", 1.0 / r.speed_ratio) << ")\n";
    md << "- Ceres from the truth and from weighted ended more than 1e-3 apart (a different local optimum) in " << r.nonlinear_disagree
       << " of " << a.experiments << " experiments\n\n";
    md << "Weighted: number of SVDs (eigen-solves, the first unweighted one included) over "
       << r.histogram_experiments << " experiments:\n\n| weight tol |";
    for (int k = 2; k <= 11; ++k) md << " " << k << (k == 11 ? "+" : "") << " |";
    md << "\n|---|";
    for (int k = 2; k <= 11; ++k) md << "---|";
    md << "\n";
    for (const auto& [tol, counts] : r.histograms) {
      md << "| " << Fmt("%g", tol) << " |";
      for (int k = 2; k <= 11; ++k)
        md << " " << Fmt("%.2f", 100.0 * counts[k] / r.histogram_experiments) << "% |";
      md << "\n";
    }
    md << "\n";
  }
  md << "## Through the LPS sensor model\n\n`lps::BearingSvd::Solve` (weighted, height known, exact azimuths from "
        "the body lines, covariance, azimuth residual) on the wMPS reference layout, "
     << pt.receivers << " receivers, 2 arc-second noise: " << Fmt("%.0f", pt.solver_ns) << " ns per solve ("
     << pt.mean_svds << " eigen-solves); the planar core alone on " << pt.receivers
     << " bearings: " << Fmt("%.0f", pt.core_ns) << " ns.\n";
  return md.str();
}

nlohmann::json Json(const Args& a, const std::vector<LayoutReport>& reps, const PluginTiming& pt) {
  nlohmann::json j;
  j["setup"] = {{"radius", a.radius},       {"robot", {a.robot_x, a.robot_y}}, {"heading", a.heading},
                {"sigma_deg", a.sigma_deg}, {"experiments", a.experiments},    {"seed", a.seed},
                {"weight_tol", a.weight_tol}, {"load_average", LoadAverage()}};
  for (const auto& p : kPaper)
    j["paper"].push_back({{"method", p.name}, {"mean", {p.mx, p.my}}, {"variance", {p.vx, p.vy}}, {"time_s", p.t}});
  for (const auto& r : reps) {
    nlohmann::json l;
    l["landmarks_count"] = r.n;
    l["layout_seed"] = r.seed;
    for (const auto& p : r.landmarks) l["landmarks"].push_back({p.x(), p.y()});
    for (const auto& m : r.methods)
      l["methods"].push_back({{"method", m.name},
                              {"mean", {m.mx, m.my}},
                              {"variance", {m.vx, m.vy}},
                              {"rmse", m.rmse},
                              {"far", m.far},
                              {"time_s", m.time_s},
                              {"failures", m.failures}});
    l["speed_ratio_weighted_over_nonlinear"] = r.speed_ratio;
    l["nonlinear_start_disagreements"] = r.nonlinear_disagree;
    l["histogram_experiments"] = r.histogram_experiments;
    for (const auto& [tol, counts] : r.histograms) l["svd_histograms"].push_back({{"weight_tol", tol}, {"counts", counts}});
    j["layouts"].push_back(l);
  }
  j["sensor_model"] = {{"receivers", pt.receivers},
                       {"solver_ns", pt.solver_ns},
                       {"core_ns", pt.core_ns},
                       {"eigen_solves", pt.mean_svds}};
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  CLI::App app{"Reproduce Table I of Shimshoni 2002 (bearings paper) with the bearing_svd variants"};
  app.add_option("--experiments", a.experiments, "experiments per layout")->check(CLI::Range(10, 1000000));
  app.add_option("--histogram-experiments", a.histogram_experiments, "experiments for the SVD-count histogram")
      ->check(CLI::Range(10, 10000000));
  app.add_option("--landmarks", a.landmarks, "landmark counts, one layout each (layout seed = index + 1)");
  app.add_option("--seed", a.seed, "noise seed");
  app.add_option("--sigma-deg", a.sigma_deg, "bearing noise, degrees");
  app.add_option("--weight-tol", a.weight_tol, "weighted convergence tolerance");
  app.add_option("--out-dir", a.out_dir, "directory for REPORT.md and report.json");
  CLI11_PARSE(app, argc, argv);
  for (int n : a.landmarks)
    if (n < 3 || n > lps::bearing::kMaxBearings) {
      std::fprintf(stderr, "--landmarks: each count must be in [3, %d]\n", lps::bearing::kMaxBearings);
      return 2;
    }

  std::vector<LayoutReport> reps;
  for (size_t k = 0; k < a.landmarks.size(); ++k) reps.push_back(RunLayout(a, a.landmarks[k], k + 1));
  const PluginTiming pt = TimePlugin();

  std::error_code ec;
  std::filesystem::create_directories(a.out_dir, ec);
  const std::string md = Markdown(a, reps, pt);
  std::ofstream(a.out_dir + "/REPORT.md") << md;
  std::ofstream(a.out_dir + "/report.json") << Json(a, reps, pt).dump(2) << "\n";
  std::fputs(md.c_str(), stdout);
  std::printf("\nwrote %s/REPORT.md and %s/report.json\n", a.out_dir.c_str(), a.out_dir.c_str());
  return 0;
}
