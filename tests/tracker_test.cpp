// Tracker: noise-free exactness on moving paths, NEES / RMSE
// statistics per motion class against the static single-revolution CRLB,
// re-initialisation after a gap and a jump, outliers rejected and counted,
// cold start while moving. Fixed seeds; sized for CI. Set
// LPS_TRACKER_EVAL_REVS=N to run every class over N revolutions and print
// the table (the same assertions apply).
#include "test_util.h"

#include <lps/model.h>
#include <lps/timing.h>
#include <lps/tracker.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace lps {
namespace {

Pose MakePose(const Vec3& T, double yaw, double pitch = 1 * kDeg, double roll = 0.5 * kDeg) {
  Pose p;
  p.T = T;
  p.C = (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitX()) *
         Eigen::AngleAxisd(roll, Vec3::UnitY()))
            .toRotationMatrix();
  return p;
}

// The motion classes of the tracking evaluation.
Trajectory Static() {
  return [](double) { return MakePose(Vec3(2.2, 3.2, 1.2), 0.3); };
}
Trajectory Circle(double speed) {
  CircleWeave c;
  c.speed = speed;
  return c;
}
// Figure eight (Gerono lemniscate 3 m x 1.5 m), ~0.5 m/s, heading along the tangent.
Trajectory FigureEight() {
  return [](double t) {
    const double W = 0.24;  // rad/s of the parameter: mean speed ~0.5 m/s
    const double s = W * t;
    const Vec3 c(2.2, 3.2, 1.2);
    const Vec3 T = c + Vec3(1.5 * std::sin(s), 0.75 * std::sin(2 * s), 0);
    const double dx = 1.5 * W * std::cos(s), dy = 1.5 * W * std::cos(2 * s);
    return MakePose(T, std::atan2(dy, dx));
  };
}
// Stop-and-go on a 3 m line along y: 1 s at 1 m/s^2, 2 s at 1 m/s, 1 s at
// -1 m/s^2, 2 s stop, then back; heading constant.
Trajectory StopAndGo() {
  return [](double t) {
    const double period = 12.0;
    double u = std::fmod(t, period);
    double dir = 1, s0 = 0;
    if (u >= 6) {
      u -= 6;
      dir = -1;
      s0 = 3;
    }
    double s;
    if (u < 1)
      s = 0.5 * u * u;
    else if (u < 3)
      s = 0.5 + (u - 1);
    else if (u < 4)
      s = 2.5 + (u - 3) - 0.5 * (u - 3) * (u - 3);
    else
      s = 3;
    return MakePose(Vec3(2.5, 1.7 + s0 + dir * s, 1.2), 0.4);
  };
}
Trajectory Turn(double deg_per_s) {
  return [deg_per_s](double t) { return MakePose(Vec3(2.2, 3.2, 1.2), 0.3 + deg_per_s * kDeg * t); };
}

struct ClassStats {
  int revs = 0, ok = 0, wrong = 0, outside = 0, rejected = 0;
  double pos_ratio = 0, rot_ratio = 0, nees = 0, model_err_rms = 0;
  int first_ok = -1;
};

struct RunOptions {
  double sigma = 2 * kArcsec;
  double dropout = 0;
  double outlier_fraction = 0;   // of hits, off by outlier_rad
  double outlier_rad = 60 * kArcsec;
  double warmup_s = 1.0;
  uint64_t seed = 1;
  double t_start = 0;            // cold start part-way: the trajectory starts here
  double gap_at = -1, gap_s = 0;  // a gap without data
  double jump_at = -1;           // a 1 m jump (kidnap) at this time
};

// chi^2 6 dof at 99.9 %.
constexpr double kChi2_6_999 = 22.458;

ClassStats RunClass(const Trajectory& traj0, int n, const RunOptions& ro, Pipeline* p) {
  Trajectory traj = [&](double t) {
    Pose q = traj0(t + ro.t_start);
    if (ro.jump_at >= 0 && t >= ro.jump_at) q.T += Vec3(1.0, 0, 0);
    return q;
  };
  SimOptions so;
  so.sigma = ro.sigma;
  so.dropout = ro.dropout;
  so.seed = ro.seed;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  const auto revs = sim.Run(traj, n);
  std::mt19937_64 rng(ro.seed * 7919 + 3);
  std::uniform_real_distribution<double> U(0, 1);
  const TransmitterCalibration& cal = test::RefCal();
  ClassStats st;
  double sp = 0, sr = 0, cp = 0, cr = 0, nees = 0, me = 0;
  int counted = 0;
  for (const auto& rev : revs) {
    const double t = (rev.t0 - so.start_ns) * 1e-9;
    if (ro.gap_at >= 0 && t >= ro.gap_at && t < ro.gap_at + ro.gap_s) continue;
    std::vector<Observation> obs;
    std::vector<Vec3> pts;  // CRLB: every receiver visible at the truth (a full static revolution)
    for (const auto& x : ExactHits(cal, test::RefMap(), rev.truth)) pts.push_back(x.landmark);
    for (const auto& h : rev.hits) {
      Observation o;
      o.receiver_id = h.receiver_id;
      o.landmark = test::RefMap().Find(h.receiver_id)->p;
      std::string e;
      EXPECT_TRUE(TimingToAngles(h, cal.omega, &o.theta[0], &o.theta[1], &e)) << e;
      for (int m = 0; m < 2; ++m)
        if (ro.outlier_fraction > 0 && U(rng) < ro.outlier_fraction)
          o.theta[m] = WrapTwoPi(o.theta[m] + (U(rng) < 0.5 ? -1 : 1) * ro.outlier_rad);
      obs.push_back(o);
    }
    SolveResult r;
    std::string stages;
    const SolveStatus s = p->Solve(obs.data(), static_cast<int>(obs.size()), cal.omega, t, &r, &stages);
    st.rejected += r.hits_rejected;
    if (std::getenv("LPS_TRACKER_DEBUG") && (s != SolveStatus::OK || r.manoeuvre || std::getenv("LPS_TRACKER_DEBUG")[0] == '2'))
      std::printf("  t %.3f %s %s: nis %.1f/%d rej %d man %d err %.3f mm: %s\n", t, ToString(s), stages.c_str(), r.nis,
                  r.nis_dof, r.hits_rejected, r.manoeuvre, 1e3 * (r.pose.T - rev.truth.T).norm(), r.message.c_str());
    if (s == SolveStatus::OK && st.first_ok < 0) st.first_ok = static_cast<int>(rev.sweep);
    if (t < ro.warmup_s) continue;
    ++st.revs;
    if (s != SolveStatus::OK) continue;
    ++st.ok;
    Vec6 e;
    e.head<3>() = r.pose.T - rev.truth.T;
    const Eigen::AngleAxisd aa(r.pose.C * rev.truth.C.transpose());
    e.tail<3>() = aa.axis() * aa.angle();
    if (e.head<3>().norm() > 0.01 || aa.angle() > 0.01) ++st.wrong;
    const double q = e.dot(r.covariance.ldlt().solve(e));
    nees += q;
    st.outside += q > kChi2_6_999;
    Mat6 crlb;
    if (PoseCovariance(cal, rev.truth, pts.data(), static_cast<int>(pts.size()), cal.sigma, &crlb)) {
      sp += e.head<3>().squaredNorm();
      sr += e.tail<3>().squaredNorm();
      cp += crlb.topLeftCorner<3, 3>().trace();
      cr += crlb.bottomRightCorner<3, 3>().trace();
      ++counted;
    }
    me += e.head<3>().squaredNorm();
  }
  if (counted) {
    st.pos_ratio = std::sqrt(sp / cp);
    st.rot_ratio = std::sqrt(sr / cr);
  }
  if (st.ok) {
    st.nees = nees / st.ok;
    st.model_err_rms = std::sqrt(me / st.ok);
  }
  return st;
}

std::unique_ptr<Pipeline> MakeTracker(const TrackerOptions* o = nullptr) {
  Config cfg = test::ReferenceConfig();
  cfg.tracking.estimator = TrackingOptions::Estimator::kTracker;
  if (o) cfg.tracking.tracker = *o;
  if (const char* q = std::getenv("LPS_TRACKER_Q")) {  // tuning: "q_lin,q_ang,inflation"
    std::sscanf(q, "%lf,%lf,%lf,%lf", &cfg.tracking.tracker.q_lin_jerk, &cfg.tracking.tracker.q_ang_jerk,
                &cfg.tracking.tracker.manoeuvre_inflation, &cfg.tracking.tracker.nis_probability);
  }
  std::string e;
  auto p = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  EXPECT_TRUE(p) << e;
  return p;
}

int EvalRevs(int ci) {
  const char* v = std::getenv("LPS_TRACKER_EVAL_REVS");
  return v && *v ? std::atoi(v) : ci;
}

void Print(const char* name, const ClassStats& s) {
  std::printf("%-28s revs %5d  pos %.3f  rot %.3f  NEES %.2f  gate %.2f %%  OK %.2f %%  wrong %d  rejected %d  "
              "first OK %d\n",
              name, s.revs, s.pos_ratio, s.rot_ratio, s.nees, s.ok ? 100.0 * s.outside / s.ok : 0.0,
              s.revs ? 100.0 * s.ok / s.revs : 0.0, s.wrong, s.rejected, s.first_ok);
}

struct ClassCase {
  const char* name;
  Trajectory traj;
  RunOptions ro;
};

std::vector<ClassCase> Classes() {
  std::vector<ClassCase> c;
  RunOptions ro;
  c.push_back({"standing still", Static(), ro});
  c.push_back({"circle 0.2 m/s", Circle(0.2), ro});
  c.push_back({"circle 0.5 m/s", Circle(0.5), ro});
  c.push_back({"circle 1.0 m/s", Circle(1.0), ro});
  c.push_back({"figure eight 0.5 m/s", FigureEight(), ro});
  c.push_back({"stop-and-go 1 m/s", StopAndGo(), ro});
  c.push_back({"turn in place 30 deg/s", Turn(30), ro});
  c.push_back({"turn in place 90 deg/s", Turn(90), ro});
  RunOptions dirty;
  dirty.outlier_fraction = 0.05;
  dirty.dropout = 0.1;
  c.push_back({"circle 0.5 dirty", Circle(0.5), dirty});
  RunOptions d20;
  d20.dropout = 0.2;
  c.push_back({"circle 0.5, 20 % blocked", Circle(0.5), d20});
  return c;
}

TEST(TrackerOptions, DefaultsAreValidAndBadValuesNamed) {
  TrackerOptions o;
  std::string e;
  EXPECT_TRUE(o.IsValid(&e)) << e;
  o.q_lin_jerk = -1;
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("q_lin_jerk"), std::string::npos) << e;
  o = TrackerOptions();
  o.gate_probability = 1.5;
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("gate_probability"), std::string::npos) << e;
}

std::string ReferenceYaml() {
  std::ifstream f(std::string(LPS_SOURCE_DIR) + "/config/lps.yaml");
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::string Replace(std::string s, const std::string& a, const std::string& b) {
  const size_t i = s.find(a);
  EXPECT_NE(i, std::string::npos) << a;
  if (i != std::string::npos) s.replace(i, a.size(), b);
  return s;
}

TEST(TrackerOptions, ConfigKeysAndLocatedErrors) {
  const std::string y = ReferenceYaml();
  EXPECT_EQ(ParseConfig(y, "ref.yaml").tracking.estimator, TrackingOptions::Estimator::kTracker);
  EXPECT_EQ(ParseConfig(Replace(y, "estimator: tracker", "estimator: chain"), "c.yaml").tracking.estimator,
            TrackingOptions::Estimator::kChain);
  const Config q = ParseConfig(Replace(y, "q_lin_jerk: 0.015", "q_lin_jerk: 0.5"), "q.yaml");
  EXPECT_EQ(q.tracking.tracker.q_lin_jerk, 0.5);
  auto error_of = [](const std::string& text) {
    try {
      ParseConfig(text, "bad.yaml");
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  std::string e = error_of(Replace(y, "estimator: tracker", "estimator: kalman"));
  EXPECT_NE(e.find("tracking.estimator"), std::string::npos) << e;
  EXPECT_NE(e.find("kalman"), std::string::npos) << e;
  e = error_of(Replace(y, "q_lin_jerk: 0.015", "q_lin_jerk: -1"));
  EXPECT_NE(e.find("bad.yaml:"), std::string::npos) << e;
  EXPECT_NE(e.find("tracking.tracker.q_lin_jerk: q_lin_jerk must be > 0"), std::string::npos) << e;
  e = error_of(Replace(y, "q_lin_jerk: 0.015", "q_lin_jerks: 0.02"));
  EXPECT_NE(e.find("tracking.tracker.q_lin_jerks: unknown key"), std::string::npos) << e;
  e = error_of(Replace(y, "iterations: 3", "iterations: three"));
  EXPECT_NE(e.find("tracking.tracker.iterations: expected an integer"), std::string::npos) << e;
}

TEST(TrackerOptions, ChiSquareQuantile) {
  // Against tabulated values.
  EXPECT_NEAR(Tracker::ChiSquareQuantile(1, 0.9999), 15.137, 1e-3);
  EXPECT_NEAR(Tracker::ChiSquareQuantile(6, 0.999), 22.458, 1e-3);
  EXPECT_NEAR(Tracker::ChiSquareQuantile(12, 0.9999), 39.1344, 1e-3);  // closed form for even dof
  EXPECT_NEAR(Tracker::ChiSquareQuantile(30, 0.99), 50.892, 1e-3);
}

TEST(Tracker, ASeedThatDoesNotExplainItsRevolutionStartsNoTrack) {
  // A seed pose 0.5 m off (a single-revolution solve spoiled by an outlier)
  // cannot be reconciled with its own revolution under the new track's
  // prior (5 cm): no track starts from it, the result says why, and the
  // next revolution seeds again. The true seed starts one.
  const Pose truth = MakePose(Vec3(2.2, 3.2, 1.2), 0.5);
  const std::vector<Observation> obs = test::ObservationsAt(truth);
  SolveInput in;
  in.calib = &test::RefCal();
  in.landmarks = &test::RefMap();
  in.obs = obs.data();
  in.num_obs = static_cast<int>(obs.size());
  in.omega = test::RefCal().omega;
  Tracker tr{TrackerOptions()};
  Pose bad = truth;
  bad.T += Vec3(0.3, -0.4, 0);
  SolveResult r;
  tr.Initialize(in, 1.0, bad, nullptr, &r);
  EXPECT_FALSE(tr.initialized());
  EXPECT_EQ(r.status, SolveStatus::HIGH_RESIDUAL);
  EXPECT_NE(r.message.find("seed does not explain"), std::string::npos) << r.message;
  EXPECT_TRUE(tr.NeedsSeed(1.0 + 1 / 30.0));
  tr.Initialize(in, 1.0, truth, nullptr, &r);
  EXPECT_TRUE(tr.initialized());
  EXPECT_EQ(r.status, SolveStatus::NOT_CONVERGED);  // converging: OK from the 3rd revolution
}

TEST(Tracker, NoiseFreeExactOnMovingPaths) {
  // sigma = 0: the model error of the tracker alone (acceptance: <= 0.05 mm RMS).
  const char* names[] = {"circle 1.0", "figure eight", "stop-and-go", "turn 90"};
  const Trajectory trajs[] = {Circle(1.0), FigureEight(), StopAndGo(), Turn(90)};
  for (int k = 0; k < 4; ++k) {
    auto p = MakeTracker();
    RunOptions ro;
    ro.sigma = 0;
    const ClassStats s = RunClass(trajs[k], EvalRevs(240), ro, p.get());
    if (std::getenv("LPS_TRACKER_EVAL_REVS")) std::printf("noise-free %-14s model error %.4f mm RMS\n", names[k], 1e3 * s.model_err_rms);
    EXPECT_LT(s.model_err_rms, 0.05e-3) << names[k];
    EXPECT_EQ(s.wrong, 0) << names[k];
    EXPECT_GE(s.ok, 0.98 * s.revs) << names[k];
  }
}

TEST(Tracker, StatisticsPerMotionClass) {
  for (const auto& c : Classes()) {
    auto p = MakeTracker();
    const ClassStats s = RunClass(c.traj, EvalRevs(420), c.ro, p.get());
    if (std::getenv("LPS_TRACKER_EVAL_REVS")) Print(c.name, s);
    SCOPED_TRACE(c.name);
    const bool dirty = c.ro.outlier_fraction > 0 || c.ro.dropout > 0;
    EXPECT_EQ(s.wrong, 0);
    EXPECT_GE(s.ok, (dirty ? 0.95 : 0.98) * s.revs);
    EXPECT_LE(s.pos_ratio, 1.5);
    EXPECT_LE(s.rot_ratio, 1.5);
    EXPECT_GE(s.nees, 4.5);
    EXPECT_LE(s.nees, 8.0);
    EXPECT_LE(s.outside, 0.01 * s.ok + 1);
  }
}

// First OK revolution at or after t_from (sweep index), and wrong OK poses, of a run.
struct Recovery {
  int first_ok_after = -1;
  int wrong = 0;
  int reinit = 0;
};
Recovery RunRecovery(const Trajectory& traj, int n, const RunOptions& ro, double t_from) {
  auto p = MakeTracker();
  SimOptions so;
  so.seed = ro.seed;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  Trajectory tr = [&](double t) {
    Pose q = traj(t + ro.t_start);
    if (ro.jump_at >= 0 && t >= ro.jump_at) q.T += Vec3(1.0, 0, 0);
    return q;
  };
  const auto revs = sim.Run(tr, n);
  Recovery rc;
  int first_after = -1;
  for (const auto& rev : revs) {
    const double t = (rev.t0 - so.start_ns) * 1e-9;
    if (ro.gap_at >= 0 && t >= ro.gap_at && t < ro.gap_at + ro.gap_s) continue;
    std::vector<Observation> obs;
    for (const auto& h : rev.hits) {
      Observation o;
      o.receiver_id = h.receiver_id;
      o.landmark = test::RefMap().Find(h.receiver_id)->p;
      std::string e;
      EXPECT_TRUE(TimingToAngles(h, test::RefCal().omega, &o.theta[0], &o.theta[1], &e)) << e;
      obs.push_back(o);
    }
    SolveResult r;
    std::string st;
    const SolveStatus s = p->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega, t, &r, &st);
    rc.reinit += st.find("tracker(init)") != std::string::npos;
    if (t >= t_from && first_after < 0) first_after = static_cast<int>(rev.sweep);
    if (s != SolveStatus::OK) continue;
    const Eigen::AngleAxisd aa(r.pose.C * rev.truth.C.transpose());
    if ((r.pose.T - rev.truth.T).norm() > 0.01 || aa.angle() > 0.01) ++rc.wrong;
    if (t >= t_from && rc.first_ok_after < 0) rc.first_ok_after = static_cast<int>(rev.sweep) - first_after;
  }
  return rc;
}

TEST(Tracker, ColdStartWhileMovingAt1mps) {
  // Started part-way along the 1 m/s circle: the first OK pose within 3
  // revolutions, and no wrong OK pose.
  for (uint64_t seed : {1u, 2u, 3u, 4u, 5u}) {
    RunOptions ro;
    ro.seed = seed;
    ro.t_start = 3.7 * seed;
    const Recovery rc = RunRecovery(Circle(1.0), 60, ro, 0.0);
    EXPECT_GE(rc.first_ok_after, 0) << seed;
    EXPECT_LE(rc.first_ok_after, 2) << seed << ": revolutions before the first OK pose";
    EXPECT_EQ(rc.wrong, 0) << seed;
    EXPECT_EQ(rc.reinit, 1) << seed;
  }
}

TEST(Tracker, ReinitialisesAfterAGap) {
  // 2 s without data on the 0.5 m/s circle: a new track, OK again within 3 revolutions.
  RunOptions ro;
  ro.seed = 8;
  ro.gap_at = 1.0;
  ro.gap_s = 2.0;
  const Recovery rc = RunRecovery(Circle(0.5), 150, ro, 3.0);
  EXPECT_EQ(rc.reinit, 2);
  EXPECT_GE(rc.first_ok_after, 0);
  EXPECT_LE(rc.first_ok_after, 2);
  EXPECT_EQ(rc.wrong, 0);
}

TEST(Tracker, ReinitialisesAfterAJump) {
  // Kidnapped: 1 m away from one revolution to the next. The track is lost
  // on that revolution, re-initialised from the chain, OK within 3.
  for (const auto& traj : {Circle(0.5), Static(), StopAndGo()}) {
    RunOptions ro;
    ro.seed = 9;
    ro.jump_at = 2.0;
    const Recovery rc = RunRecovery(traj, 120, ro, 2.0);
    EXPECT_EQ(rc.reinit, 2);
    EXPECT_GE(rc.first_ok_after, 0);
    EXPECT_LE(rc.first_ok_after, 2);
    EXPECT_EQ(rc.wrong, 0);
  }
}

TEST(Tracker, OutliersAreRejectedAndCounted) {
  // 5 % of hits 1' (30 sigma) off while moving at 0.5 m/s: they are gated and
  // counted (about as many as were injected), and the poses stay honest.
  auto p = MakeTracker();
  RunOptions ro;
  ro.seed = 12;
  ro.outlier_fraction = 0.05;
  const int n = 240;
  const ClassStats s = RunClass(Circle(0.5), n, ro, p.get());
  const double injected = 0.05 * 12 * n;
  EXPECT_GT(s.rejected, 0.7 * injected);
  EXPECT_LT(s.rejected, 1.3 * injected);
  EXPECT_EQ(s.wrong, 0);
  EXPECT_GE(s.ok, 0.95 * s.revs);
  EXPECT_LT(s.nees, 8.0);
}

TEST(Tracker, TrackerOnlyWithFewReceivers) {
  // Two receivers per revolution cannot give a single-revolution pose; the
  // tracker keeps going on them with an honest (growing) covariance.
  auto p = MakeTracker();
  SimOptions so;
  so.seed = 4;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  const auto revs = sim.Run(Circle(0.2), 90);
  int ok_two = 0;
  for (const auto& rev : revs) {
    std::vector<Observation> obs;
    for (const auto& h : rev.hits) {
      Observation o;
      o.receiver_id = h.receiver_id;
      o.landmark = test::RefMap().Find(h.receiver_id)->p;
      std::string e;
      ASSERT_TRUE(TimingToAngles(h, test::RefCal().omega, &o.theta[0], &o.theta[1], &e));
      obs.push_back(o);
    }
    if (rev.sweep >= 60 && obs.size() > 2) obs.resize(2);
    SolveResult r;
    std::string st;
    const SolveStatus s = p->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega,
                                   (rev.t0 - so.start_ns) * 1e-9, &r, &st);
    if (rev.sweep >= 60) {
      EXPECT_EQ(st, "tracker");
      if (s == SolveStatus::OK) {
        ++ok_two;
        EXPECT_LT((r.pose.T - rev.truth.T).norm(), 5 * std::sqrt(r.covariance.topLeftCorner<3, 3>().trace()) + 1e-4);
      }
    }
  }
  EXPECT_GT(ok_two, 0);
}

}  // namespace
}  // namespace lps
