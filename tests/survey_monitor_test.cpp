// Survey monitoring (lps/survey_monitor.h) through the core
// pipeline, offline: a drive of the reference layout (calib::DrivePath, the
// calibration tests' path) at sigma = 2", the tracker as estimator. A
// receiver moved by 0.5 mm during the run is flagged within 10 s with the
// displacement; a clean run flags nothing; action exclude leaves the flagged
// receiver out of the solve; the options are validated by field.
#include "test_util.h"
#include "../bench/calibration/room_layout.h"

#include <lps/calibration_ba.h>
#include <lps/survey_monitor.h>
#include <Eigen/Eigenvalues>
#include <lps/simulator.h>
#include <lps/model.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <set>

namespace lps {
namespace {

struct MonitorRun {
  std::vector<SurveyFlag> flags;
  int revolutions = 0, ok = 0, tests = 0, monitored = 0;
  double max_ratio = 0;
  // After the first flag: OK poses, and those that used every receiver.
  int ok_after_flag = 0, full_after_flag = 0, with_flagged = 0, flags_first_id = 0;
  double max_pos_err_after_flag = 0;  // m, over OK poses 2 s after the flag on
};

// `revolutions` of DrivePath; from t_move (s) on, receiver `moved_id` is at
// its configured position + `move` (the configuration keeps the old one).
MonitorRun Drive(const Config& cfg, int revolutions, uint64_t seed, int moved_id = 0, const Vec3& move = Vec3::Zero(),
               double t_move = 1e9) {
  MonitorRun out;
  const TransmitterCalibration& cal = cfg.transmitters.at(0).calib;
  LandmarkMap moved;
  for (Landmark l : cfg.landmarks.all()) {
    if (l.id == moved_id) l.p += move;
    moved.Add(l);
  }
  SimOptions so;
  so.seed = seed;
  // Measurement only (SurveyMonitorMeasure): the hits' noise; 0 gives T its
  // noise-free value, the non-centrality of the test.
  if (const char* e = std::getenv("LPS_MEASURE_SIM_SIGMA_ARCSEC")) so.sigma = std::atof(e) * kArcsec;
  Simulator before(cal, cfg.landmarks, so);
  so.seed = seed + 1000;
  Simulator after(cal, moved, so);
  std::string err;
  auto pipe = Pipeline::Create(test::Plugins(), cfg.transmitters.at(0), cfg, &err);
  EXPECT_TRUE(pipe) << err;
  if (!pipe) return out;
  const double period = cal.PeriodSeconds();
  const int64_t period_ns = static_cast<int64_t>(std::llround(PeriodNs(cal.omega)));
  const int64_t t0_ns = 1700000000000000000LL;
  std::vector<Observation> obs;
  SolveResult res;
  std::string stages;
  double t_flag = -1;
  for (int k = 0; k < revolutions; ++k) {
    const double t = k * period;
    Simulator& sim = t >= t_move ? after : before;
    const SimRevolution rv = sim.Revolution(k, t0_ns + k * period_ns, [&](double dt) { return calib::DrivePath(t + dt); });
    obs.clear();
    for (const auto& h : rv.hits) {
      Observation o;
      o.receiver_id = h.receiver_id;
      o.landmark = cfg.landmarks.Find(h.receiver_id)->p;
      if (TimingToAngles(h, cal.omega, &o.theta[0], &o.theta[1], &err)) obs.push_back(o);
    }
    pipe->Solve(obs.data(), static_cast<int>(obs.size()), cal.omega, t, &res, &stages);
    ++out.revolutions;
    if (std::getenv("LPS_MON_TRACE") && t > t_move - 0.2 && t < t_move + 3)
      std::printf("t %.3f %s rej %d man %d nis %.1f/%d err %.3f mm stages %s\n", t, ToString(res.status), res.hits_rejected,
                  res.manoeuvre, res.nis, res.nis_dof, 1e3 * (res.pose.T - rv.truth.T).norm(), stages.c_str());
    if (std::getenv("LPS_MON_TRACE_T") && moved_id && k % 30 == 29 && t > t_move - 1 && t < t_move + 11) {
      // Per block after the move: every receiver's T / threshold and hits.
      std::printf("t %5.1f:", t - t_move);
      for (const auto& st : pipe->survey_monitor()->State())
        std::printf(" %s%d %.2f(%d)", st.receiver_id == moved_id ? "*" : "", st.receiver_id,
                    st.statistic / std::max(1e-9, pipe->survey_monitor()->threshold(st.dof)), st.hits);
      std::printf("\n");
    }
    if (res.status != SolveStatus::OK) continue;
    ++out.ok;
    if (t_flag >= 0) {
      ++out.ok_after_flag;
      bool seen = false;
      for (const auto& o : obs) seen |= o.receiver_id == out.flags_first_id;
      out.with_flagged += seen;
      out.full_after_flag += seen && res.receivers_used == static_cast<int>(obs.size());
      if (t > t_flag + 2) out.max_pos_err_after_flag = std::max(out.max_pos_err_after_flag, (res.pose.T - rv.truth.T).norm());
    }
    if (t_flag < 0 && !pipe->survey_monitor()->flags().empty()) {
      t_flag = t;
      out.flags_first_id = pipe->survey_monitor()->flags()[0].receiver_id;
    }
  }
  const SurveyMonitor* mon = pipe->survey_monitor();
  out.flags = mon->flags();
  out.tests = mon->tests();
  out.monitored = mon->revolutions_used();
  out.max_ratio = mon->max_ratio();
  return out;
}

Config WithMonitoring(MonitoringOptions::Action a) {
  Config c = test::ReferenceConfig();
  c.monitoring.enabled = true;
  c.monitoring.action = a;
  return c;
}

// The monitor alone, fed the true motion of each revolution: the fitted
// displacement of a moved receiver is its move, to its noise.
RevolutionMotion TrueMotion(double t) {
  const double h = 1e-3;
  const Pose p0 = calib::DrivePath(t), pm = calib::DrivePath(t - h), pp = calib::DrivePath(t + h);
  RevolutionMotion m;
  m.pose = p0;
  m.v = (pp.T - pm.T) / (2 * h);
  m.a = (pp.T - 2 * p0.T + pm.T) / (h * h);
  const Vec3 rp = so3::Log(pp.C * p0.C.transpose()), rm = so3::Log(pm.C * p0.C.transpose());
  m.w = (rp - rm) / (2 * h);
  m.alpha = (rp + rm) / (h * h);
  return m;
}

TEST(SurveyMonitor, ExactMotionRecoversTheMove) {
  const Config cfg = test::ReferenceConfig();
  const TransmitterCalibration& cal = cfg.transmitters.at(0).calib;
  MonitoringOptions mo;
  mo.action = MonitoringOptions::Action::kReport;
  for (int id : {2, 4}) {
    const Vec3 move = id == 2 ? Vec3(0.3e-3, 0.3e-3, 0.2e-3) : id == 4 ? Vec3(-0.2e-3, 0.35e-3, -0.3e-3) : Vec3(0, 0, -0.5e-3);
    LandmarkMap moved;
    for (Landmark l : cfg.landmarks.all()) {
      if (l.id == id) l.p += move;
      moved.Add(l);
    }
    SimOptions so;
    so.seed = 5 + id;
    Simulator sim(cal, moved, so);
    SurveyMonitor mon(mo, cal, cfg.landmarks);
    std::string err;
    for (int k = 0; k < 30 * 12; ++k) {
      const double t = k * cal.PeriodSeconds();
      const SimRevolution rv = sim.Revolution(k, 1700000000000000000LL + k * 33333333LL,
                                              [&](double dt) { return calib::DrivePath(t + dt); });
      std::vector<Observation> obs;
      for (const auto& hh : rv.hits) {
        Observation o;
        o.receiver_id = hh.receiver_id;
        if (TimingToAngles(hh, cal.omega, &o.theta[0], &o.theta[1], &err)) obs.push_back(o);
      }
      mon.Add(obs.data(), static_cast<int>(obs.size()), cal.omega, t, TrueMotion(t));
    }
    ASSERT_GE(mon.flags().size(), 1u) << id;
    const SurveyFlag& f = mon.flags()[0];
    std::printf("exact motion: receiver %d moved (%.3f %.3f %.3f) mm: flagged receiver %d, fitted (%.3f %.3f %.3f) mm, chi2 %.0f\n",
                id, 1e3 * move.x(), 1e3 * move.y(), 1e3 * move.z(), f.receiver_id, 1e3 * f.displacement.x(),
                1e3 * f.displacement.y(), 1e3 * f.displacement.z(), f.statistic);
    EXPECT_EQ(f.receiver_id, id);
    // The fit is unbiased with the exact motion: its error within the
    // chi^2(3) 0.9999 quantile of its own covariance (information^-1).
    const Vec3 e = f.displacement - move;
    std::printf("  Mahalanobis^2 %.1f at %.1f s, sd %.3f %.3f %.3f mm\n", e.dot(f.information * e), f.t_s,
                1e3 * std::sqrt(f.information.inverse()(0, 0)), 1e3 * std::sqrt(f.information.inverse()(1, 1)),
                1e3 * std::sqrt(f.information.inverse()(2, 2)));
    EXPECT_LT(e.dot(f.information * e), 21.1) << id;
  }
}

// The second calibration layout: 12 receivers around an 8 m x 6 m room
// (bench/calibration's room layout).
Config RoomConfig(MonitoringOptions::Action a) {
  Config c = WithMonitoring(a);
  bench::SetRoomLayout(&c);
  return c;
}

// A move of 0.5 mm in a fixed-seed random direction, 20 s into the drive:
// flagged within 10 s, that receiver and no other, the displacement within
// its stated covariance of the move.
void ExpectFlagged(const Config& cfg, const char* layout, const std::vector<int>& ids, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, 1);
  const double t_move = 20.0;
  for (int id : ids) {
    const Vec3 move = 0.5e-3 * Vec3(g(rng), g(rng), g(rng)).normalized();
    const MonitorRun r = Drive(cfg, 30 * 37, seed + id, id, move, t_move);
    ASSERT_GE(r.flags.size(), 1u) << layout << " receiver " << id << ": not flagged; largest T/threshold " << r.max_ratio;
    const SurveyFlag& f = r.flags[0];
    const Vec3 e = f.displacement - move;
    const Vec3 sd = f.information.inverse().diagonal().cwiseSqrt();
    std::printf("%s: receiver %d moved (%.3f %.3f %.3f) mm: flagged %.1f s after, chi2 %.0f > %.1f (next %.0f), fitted "
                "(%.3f %.3f %.3f) +- (%.3f %.3f %.3f) mm, Mahalanobis^2 %.1f, %zu flag(s)\n",
                layout, id, 1e3 * move.x(), 1e3 * move.y(), 1e3 * move.z(), f.t_s - t_move, f.statistic, f.threshold,
                f.second_statistic, 1e3 * f.displacement.x(), 1e3 * f.displacement.y(), 1e3 * f.displacement.z(),
                1e3 * sd.x(), 1e3 * sd.y(), 1e3 * sd.z(), e.dot(f.information * e), r.flags.size());
    EXPECT_EQ(f.receiver_id, id) << layout;
    EXPECT_GT(f.t_s, t_move);
    EXPECT_LE(f.t_s - t_move, 10.0) << layout << " receiver " << id;
    EXPECT_FALSE(f.outliers);
    EXPECT_TRUE(f.measured);
    EXPECT_LT(e.dot(f.information * e), 21.1) << layout << " receiver " << id;  // chi^2(3) at 0.9999
    EXPECT_EQ(r.flags.size(), 1u) << "a second receiver flagged: " << (r.flags.size() > 1 ? r.flags[1].receiver_id : 0);
  }
}

// Every receiver of the room layout, each moved in its own run.
TEST(SurveyMonitor, MovedReceiverFlaggedWithinTenSecondsRoom) {
  ExpectFlagged(RoomConfig(MonitoringOptions::Action::kExclude), "room", {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12}, 17);
}

// The reference layout (the wMPS paper's: receivers 2-5 on one line at the
// ceiling, 1 and 6 low): the displacement of one of the collinear receivers
// is nearly explained by a neighbour's on the line (T of the next within a
// few %), so the attribution depends on the model being right: T over the
// span since the move, not over a window that starts before it (then 4 and 5
// were named as 3; docs/calibration.md). The right receiver, within 10 s.
TEST(SurveyMonitor, MovedReceiverFlaggedWithinTenSecondsReference) {
  const Config cfg = WithMonitoring(MonitoringOptions::Action::kExclude);
  std::mt19937_64 rng(17);
  std::normal_distribution<double> g(0, 1);
  for (int id : {2, 3, 4, 5}) {
    const Vec3 move = 0.5e-3 * Vec3(g(rng), g(rng), g(rng)).normalized();
    const MonitorRun r = Drive(cfg, 30 * 32, 17 + id, id, move, 20.0);
    ASSERT_GE(r.flags.size(), 1u) << "receiver " << id;
    const SurveyFlag& f = r.flags[0];
    std::printf("reference: receiver %d moved: receiver %d flagged %.1f s after (span from %.1f s), chi2 %.0f > %.1f "
                "(next %.0f), %d alternative(s), %zu flag(s)\n",
                id, f.receiver_id, f.t_s - 20.0, f.since_s, f.statistic, f.threshold, f.second_statistic,
                f.alternative_count, r.flags.size());
    EXPECT_EQ(f.receiver_id, id);
    EXPECT_GT(f.t_s, 20.0);
    EXPECT_LE(f.t_s - 20.0, 10.0);
    EXPECT_GE(f.since_s, 20.0 - 1e-9) << "the span of T starts before the move";
    EXPECT_FALSE(f.outliers);
  }
}

// Receiver 5 of the reference layout, on the ceiling line with 2-4: over
// 10 seeds its move is explained by receiver 4's about as well, so some flags
// are raised without the attribution margin (ambiguous, after
// ambiguous_blocks tests) and some name 4. Every flag names the moved
// receiver or lists it as an alternative, within 10 s.
TEST(SurveyMonitor, AFlagListsTheReceiversThatExplainItAlmostAsWell) {
  const Config cfg = WithMonitoring(MonitoringOptions::Action::kExclude);
  int ambiguous = 0, listed = 0;
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    std::mt19937_64 rng(seed * 31 + 5);
    std::normal_distribution<double> g(0, 1);
    const Vec3 move = 0.5e-3 * Vec3(g(rng), g(rng), g(rng)).normalized();
    const MonitorRun r = Drive(cfg, 30 * 31, 100 + seed, 5, move, 20.0);
    ASSERT_GE(r.flags.size(), 1u) << "seed " << seed;
    const SurveyFlag& f = r.flags[0];
    std::string alt;
    bool in_alt = false;
    for (int q = 0; q < f.alternative_count; ++q) {
      alt += std::to_string(f.alternatives[q]) + ' ';
      in_alt |= f.alternatives[q] == 5;
    }
    std::printf("seed %d: receiver %d flagged %.1f s after%s, alternatives [%s], chi2 %.0f (next %.0f)\n",
                static_cast<int>(seed), f.receiver_id, f.t_s - 20.0, f.ambiguous ? " (ambiguous)" : "", alt.c_str(),
                f.statistic, f.second_statistic);
    EXPECT_LE(f.t_s - 20.0, 10.0) << "seed " << seed;
    EXPECT_TRUE(f.receiver_id == 5 || in_alt) << "seed " << seed << ": receiver " << f.receiver_id;
    if (f.ambiguous) {
      ++ambiguous;
      EXPECT_GE(f.alternative_count, 1);
      EXPECT_LT(f.statistic - f.second_statistic, cfg.monitoring.attribution_margin);
    }
    listed += f.receiver_id != 5;
  }
  EXPECT_GE(ambiguous, 1);
  EXPECT_GE(listed, 1);
}

// action: exclude: from the flag on, the solves leave the receiver out, and
// the poses are as good as without the moved receiver.
TEST(SurveyMonitor, ExcludeLeavesTheFlaggedReceiverOut) {
  const Config cfg = RoomConfig(MonitoringOptions::Action::kExclude);
  const Vec3 move(0.0, 0.0, 2e-3);
  const MonitorRun r = Drive(cfg, 30 * 25, 7, 5, move, 8.0);
  ASSERT_EQ(r.flags.size(), 1u);
  EXPECT_EQ(r.flags[0].receiver_id, 5);
  EXPECT_TRUE(r.flags[0].excluded);
  ASSERT_GT(r.ok_after_flag, 200);
  EXPECT_GT(r.with_flagged, 200);
  EXPECT_EQ(r.full_after_flag, 0) << "a solve after the flag used every receiver";
  EXPECT_LT(r.max_pos_err_after_flag, 1e-3);
}

// A clean 10-minute drive (18000 revolutions, offline: about 1.5 s each) of
// each layout: nothing flagged. 3000 tests of 6 receivers, 6000 of 12, at a
// false-alarm rate of 1e-9 per test.
TEST(SurveyMonitor, CleanTenMinuteDriveFlagsNothing) {
  int n = 30 * 600;
  if (const char* e = std::getenv("LPS_MONITOR_REVOLUTIONS")) n = std::atoi(e);
  const Config ref = WithMonitoring(MonitoringOptions::Action::kExclude);
  const Config room = RoomConfig(MonitoringOptions::Action::kExclude);
  for (const Config* cfg : {&ref, &room}) {
    const uint64_t seed = cfg == &ref ? 1 : 2;
    const MonitorRun r = Drive(*cfg, n, seed);
    std::printf("%s seed %llu: %d revolutions, %d OK, %d monitored, %d tests, largest T/threshold %.3f, %zu flag(s)\n",
                cfg == &ref ? "reference" : "room", static_cast<unsigned long long>(seed), r.revolutions, r.ok,
                r.monitored, r.tests, r.max_ratio, r.flags.size());
    EXPECT_TRUE(r.flags.empty()) << "receiver " << r.flags[0].receiver_id << " flagged at " << r.flags[0].t_s
                                 << " s, chi2 " << r.flags[0].statistic;
    EXPECT_GT(r.monitored, r.revolutions * 9 / 10);
    EXPECT_GT(r.tests, (n / 30 - 10) * static_cast<int>(cfg->landmarks.size()) * 9 / 10);
  }
}

TEST(SurveyMonitor, OptionsAreValidatedByField) {
  const std::string base = std::string("plugin_dir: ") + LPS_PLUGIN_DIR + R"(
transmitters:
  - id: 1
    rev_per_s: 30
    planes:
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
    chain: [closed_form_3pt, ml_refine]
landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
)";
  auto err = [&](const std::string& mon) {
    try {
      ParseConfig(base + "monitoring:\n" + mon, "m.yaml");
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(err("  window_s: 0.5\n").find("monitoring.window_s"), std::string::npos) << err("  window_s: 0.5\n");
  EXPECT_NE(err("  window_s: 4.5\n").find("whole number"), std::string::npos);
  EXPECT_NE(err("  false_alarm: 0.5\n").find("m.yaml:12: monitoring.false_alarm"), std::string::npos)
      << err("  false_alarm: 0.5\n");
  EXPECT_NE(err("  action: drop\n").find("monitoring.action: expected exclude or report"), std::string::npos);
  EXPECT_NE(err("  min_receivers: 3\n").find("monitoring.min_receivers"), std::string::npos);
  EXPECT_NE(err("  outlier_sigma: 1\n").find("monitoring.outlier_sigma"), std::string::npos);
  EXPECT_NE(err("  windows: 5\n").find("monitoring.windows: unknown key"), std::string::npos);
  EXPECT_NE(err("  ambiguous_blocks: -1\n").find("m.yaml:12: monitoring.ambiguous_blocks"), std::string::npos)
      << err("  ambiguous_blocks: -1\n");
  EXPECT_NE(err("  alternative_ratio: 0\n").find("monitoring.alternative_ratio: must be in (0, 1]"), std::string::npos)
      << err("  alternative_ratio: 0\n");
  EXPECT_NE(err("  attribution_margin: -1\n").find("monitoring.attribution_margin"), std::string::npos);
  EXPECT_EQ(err("  ambiguous_blocks: 0\n  alternative_ratio: 1\n"), "");
  EXPECT_EQ(err("  action: exclude\n  window_s: 6\n  block_s: 2\n"), "");
  const Config c = ParseConfig(base + "monitoring:\n  action: exclude\n  enabled: false\n", "m.yaml");
  EXPECT_FALSE(c.monitoring.enabled);
  EXPECT_EQ(c.monitoring.action, MonitoringOptions::Action::kExclude);
  EXPECT_EQ(ParseConfig(base, "m.yaml").monitoring.action, MonitoringOptions::Action::kReport);
}

// A measurement, not a check (run with --gtest_also_run_disabled_tests
// --gtest_filter='SurveyMonitorMeasure.*'; docs/calibration.md quotes it): per
// receiver of both layouts, 10 seeds of a 0.5 mm move in a random direction
// 20 s into the drive, how often the right receiver is flagged within 10 s,
// a wrong one, or none. LPS_MEASURE_WINDOW_S sets monitoring.window_s,
// LPS_MEASURE_FALSE_ALARM monitoring.false_alarm, LPS_MEASURE_MOVE_MM the
// move (0.5), LPS_MEASURE_LAYOUT 0 (reference) or 1 (room) alone,
// LPS_MEASURE_RECEIVERS a comma list of receiver ids alone, LPS_MEASURE_SEEDS
// the seeds (10), LPS_MEASURE_SIM_SIGMA_ARCSEC the hits' noise (0: noise-free,
// which flags exactly the moves whose non-centrality exceeds the threshold).
TEST(SurveyMonitorMeasure, DISABLED_PerReceiverDetection) {
  const char* only_layout = std::getenv("LPS_MEASURE_LAYOUT");
  std::set<int> only_rx;
  if (const char* e = std::getenv("LPS_MEASURE_RECEIVERS"))
    for (const char* c = e; *c;) {
      char* end = nullptr;
      const long id = std::strtol(c, &end, 10);
      if (end == c) break;
      only_rx.insert(static_cast<int>(id));
      c = *end == ',' ? end + 1 : end;
    }
  for (int layout = 0; layout < 2; ++layout) {
    if (only_layout && std::atoi(only_layout) != layout) continue;
    Config cfg = layout == 0 ? WithMonitoring(MonitoringOptions::Action::kExclude)
                             : RoomConfig(MonitoringOptions::Action::kExclude);
    if (const char* w = std::getenv("LPS_MEASURE_WINDOW_S")) cfg.monitoring.window_s = std::atof(w);
    if (const char* fa = std::getenv("LPS_MEASURE_FALSE_ALARM")) cfg.monitoring.false_alarm = std::atof(fa);
    const char* mm = std::getenv("LPS_MEASURE_MOVE_MM");
    const double move_m = (mm ? std::atof(mm) : 0.5) * 1e-3;
    for (const auto& l : cfg.landmarks.all()) {
      if (!only_rx.empty() && !only_rx.count(l.id)) continue;
      int right = 0, listed = 0, none = 0, ambiguous = 0;
      double cos_none = 0, cos_flagged = 0;
      std::string wrong, cases;
      double latest = 0;
      const char* ns = std::getenv("LPS_MEASURE_SEEDS");
      const uint64_t seeds = ns ? static_cast<uint64_t>(std::atoi(ns)) : 10;
      for (uint64_t seed = 1; seed <= seeds; ++seed) {
        std::mt19937_64 rng(seed * 31 + static_cast<uint64_t>(l.id));
        std::normal_distribution<double> g(0, 1);
        const Vec3 move = move_m * Vec3(g(rng), g(rng), g(rng)).normalized();
        const MonitorRun r = Drive(cfg, 30 * 31, 100 + seed, l.id, move, 20.0);
        // |cos| of the move with the receiver's line of sight from the
        // transmitter over the 10 s after it (a bearing does not see a move
        // along it: only the path's parallax does).
        double cos_los = 0;
        for (int q = 0; q <= 10; ++q) {
          const Vec3 los = (l.p - calib::DrivePath(20.0 + q).T).normalized();
          cos_los += std::fabs(los.dot(move.normalized())) / 11;
        }
        if (r.flags.empty() || r.flags[0].t_s - 20.0 > 10.0) {
          ++none;
          cos_none += cos_los;
          continue;
        }
        cos_flagged += cos_los;
        const SurveyFlag& f = r.flags[0];
        ambiguous += f.ambiguous;
        latest = std::max(latest, f.t_s - 20.0);
        bool alt = false;
        for (int q = 0; q < f.alternative_count; ++q) alt |= f.alternatives[q] == l.id;
        if (f.receiver_id == l.id) {
          ++right;
        } else if (alt) {
          ++listed;
          char c[48];
          std::snprintf(c, sizeof c, " %d (seed %d)", f.receiver_id, static_cast<int>(seed));
          cases += c;
        } else {
          char c[48];
          std::snprintf(c, sizeof c, "%d (seed %d) ", f.receiver_id, static_cast<int>(seed));
          wrong += c;
        }
      }
      std::printf("%s receiver %2d: named %2d, an alternative of [%s] %d, wrong [%s], none %d; %d ambiguous; latest %.0f s "
                  "after the move; mean |cos| of the move with the line of sight: flagged %.2f, not %.2f\n",
                  layout == 0 ? "reference" : "room", l.id, right, cases.c_str(), listed, wrong.c_str(), none, ambiguous,
                  latest, cos_flagged / std::max(1, static_cast<int>(seeds) - none), cos_none / std::max(1, none));
    }
  }
}

// A measurement, not a test (no assertions): how much a motion prior could
// add to survey monitoring. Noise-free information A (3x3) about a receiver's
// move over the 10 s after it, from every hit of the drive's revolutions at
// their true poses (docs/calibration.md, "Survey monitoring"), with the pose
// taken as
//   free per revolution (what SurveyMonitor does: the projection),
//   smooth: a pose offset that is a polynomial in time of degree d over each
//     block of B revolutions (a motion prior stiffer than the tracker's when
//     B is long; 1 s blocks, cubic, and the whole 10 s, cubic),
//   known (no nuisance: an upper bound nothing reaches).
// For each, of 100 random directions of a 0.5 mm move, how many have the
// non-centrality d^T A d above the monitor's threshold (window 10 s,
// false_alarm 1e-9). LPS_MEASURE_MOVE_MM sets the move.
TEST(SurveyMonitorMeasure, DISABLED_InformationWithASmoothPose) {
  const Config cfg = WithMonitoring(MonitoringOptions::Action::kReport);
  const TransmitterCalibration& cal = cfg.transmitters.at(0).calib;
  SurveyMonitor mon(cfg.monitoring, cal, cfg.landmarks);
  const double threshold = mon.threshold(3);
  const char* mm = std::getenv("LPS_MEASURE_MOVE_MM");
  const double move_m = (mm ? std::atof(mm) : 0.5) * 1e-3;
  SimOptions so;
  so.sigma = 0;
  Simulator sim(cal, cfg.landmarks, so);
  const double period = cal.PeriodSeconds();
  const int64_t period_ns = static_cast<int64_t>(std::llround(PeriodNs(cal.omega)));
  const int n_rev = static_cast<int>(std::lround(10.0 / period));
  struct Rev {
    Pose pose;
    double t = 0;
    std::vector<int> ids;
  };
  std::vector<Rev> revs;
  for (int k = 0; k < n_rev; ++k) {
    const double t = 20.0 + k * period;
    const SimRevolution rv = sim.Revolution(k, k * period_ns, [&](double dt) { return calib::DrivePath(t + dt); });
    Rev r;
    r.pose = rv.truth;
    r.t = t;
    for (const auto& h : rv.hits) r.ids.push_back(h.receiver_id);
    revs.push_back(r);
  }
  std::printf("threshold %.1f (3 dof), %d revolutions over 10 s, move %.2f mm\n", threshold, n_rev, 1e3 * move_m);
  for (int id : {1, 2, 3, 4, 5, 6}) {
    // Per revolution: H (pose, 6 columns) and J (receiver id's landmark), in units of sigma.
    auto rows = [&](const Rev& r, Eigen::MatrixXd* H, Eigen::MatrixXd* J) {
      const int m = static_cast<int>(r.ids.size());
      H->setZero(2 * m, 6);
      J->setZero(2 * m, 3);
      for (int q = 0; q < m; ++q) {
        const Eigen::Matrix<double, 2, 6> Jp = HitAngleJacobian(cal, r.pose, cfg.landmarks.Find(r.ids[q])->p) / cal.sigma;
        H->middleRows<2>(2 * q) = Jp;
        if (r.ids[q] == id) J->middleRows<2>(2 * q) = -Jp.leftCols<3>();  // dP_b/dL = C^T = -dP_b/ddp
      }
    };
    auto smooth = [&](int block, int degree) {
      Mat3 A = Mat3::Zero();
      for (int b0 = 0; b0 < n_rev; b0 += block) {
        const int b1 = std::min(n_rev, b0 + block);
        const int np = 6 * (degree + 1);
        Eigen::MatrixXd N = Eigen::MatrixXd::Zero(np, np), C = Eigen::MatrixXd::Zero(np, 3);
        Mat3 D = Mat3::Zero();
        const double mid = 0.5 * (revs[b0].t + revs[b1 - 1].t), half = std::max(1e-9, 0.5 * (revs[b1 - 1].t - revs[b0].t));
        for (int i = b0; i < b1; ++i) {
          Eigen::MatrixXd H, J;
          rows(revs[i], &H, &J);
          const double tau = (revs[i].t - mid) / half;
          Eigen::VectorXd phi(degree + 1);
          for (int j = 0; j <= degree; ++j) phi(j) = std::pow(tau, j);
          const Eigen::MatrixXd HH = H.transpose() * H, HJ = H.transpose() * J;
          for (int a = 0; a <= degree; ++a) {
            C.middleRows<6>(6 * a) += phi(a) * HJ;
            for (int c = 0; c <= degree; ++c) N.block<6, 6>(6 * a, 6 * c) += phi(a) * phi(c) * HH;
          }
          D += J.transpose() * J;
        }
        A += D - C.transpose() * N.ldlt().solve(C);
      }
      return A;
    };
    Mat3 free = Mat3::Zero(), known = Mat3::Zero();
    for (const Rev& r : revs) {
      Eigen::MatrixXd H, J;
      rows(r, &H, &J);
      const Eigen::MatrixXd HH = H.transpose() * H;
      free += J.transpose() * J - (H.transpose() * J).transpose() * HH.ldlt().solve(H.transpose() * J);
      known += J.transpose() * J;
    }
    const Mat3 block1 = smooth(static_cast<int>(std::lround(1.0 / period)), 3), whole = smooth(n_rev, 3);
    auto count = [&](const Mat3& A) {
      int over = 0;
      for (uint64_t seed = 1; seed <= 100; ++seed) {
        std::mt19937_64 rng(seed * 31 + static_cast<uint64_t>(id));
        std::normal_distribution<double> g(0, 1);
        const Vec3 d = move_m * Vec3(g(rng), g(rng), g(rng)).normalized();
        over += d.dot(A * d) > threshold;
      }
      return over;
    };
    auto eig = [&](const Mat3& A) {
      Eigen::SelfAdjointEigenSolver<Mat3> es(A);
      const Vec3 e = es.eigenvalues().cwiseMax(0) * move_m * move_m;
      char b[96];
      std::snprintf(b, sizeof b, "T along its axes %.0f/%.0f/%.0f", e(0), e(1), e(2));
      return std::string(b);
    };
    std::printf("receiver %d: of 100 directions over the threshold: free pose %d (%s); smooth, cubic per 1 s %d (%s); "
                "cubic over 10 s %d (%s); known pose %d (%s)\n",
                id, count(free), eig(free).c_str(), count(block1), eig(block1).c_str(), count(whole),
                eig(whole).c_str(), count(known), eig(known).c_str());
  }
}

}  // namespace
}  // namespace lps
