// Motion scenarios: continuous trajectories with the intended
// speeds and rates, events, and simulated hits that reproduce the truth
// through the model.
#include "test_util.h"

#include <lps/model.h>
#include <lps/motion_scenarios.h>
#include <lps/timing.h>

namespace lps {
namespace {

MotionScenario Get(const std::string& name) { return test::MotionScenarioByName(name); }

bool NearJump(const MotionScenario& sc, double t, double h) {
  for (const auto& e : sc.events)
    if (e.type == ScenarioEventType::kJump && t <= e.t_s + h && t + h >= e.t_s - h) return true;
  return false;
}

// Rotation vector of C_b C_a^T (about the fixed N axes).
Vec3 RotVec(const Mat3& a, const Mat3& b) {
  const Eigen::AngleAxisd aa(b * a.transpose());
  return aa.axis() * aa.angle();
}

TEST(MotionScenarios, EveryNameBuildsAndUnknownNamesAreListed) {
  EXPECT_EQ(MotionScenarioNames().size(), 14u);
  for (const auto& n : MotionScenarioNames()) {
    const MotionScenario sc = Get(n);
    EXPECT_EQ(sc.name, n);
    EXPECT_FALSE(sc.description.empty());
    EXPECT_TRUE(static_cast<bool>(sc.trajectory));
    EXPECT_GT(sc.Revolutions(test::RefCal()), 200);
  }
  MotionScenario sc;
  std::string e;
  EXPECT_FALSE(MakeMotionScenario("circle_7", &sc, &e));
  EXPECT_NE(e.find("circle_7"), std::string::npos);
  EXPECT_NE(e.find("figure_eight_0.5"), std::string::npos);
}

TEST(MotionScenarios, TrajectoriesAreContinuousWithinTheirSpeedAndRateBounds) {
  const double h = 1e-3;
  for (const auto& n : MotionScenarioNames()) {
    SCOPED_TRACE(n);
    const MotionScenario sc = Get(n);
    double vmax = 0, wmax = 0;
    const Volume vol;
    for (double t = 0; t < sc.duration_s; t += h) {
      const Pose a = sc.trajectory(t), b = sc.trajectory(t + h);
      for (int i = 0; i < 3; ++i) {
        EXPECT_GE(a.T[i], vol.lo[i] - 1e-9);
        EXPECT_LE(a.T[i], vol.hi[i] + 1e-9);
      }
      if (NearJump(sc, t, h)) continue;
      vmax = std::max(vmax, (b.T - a.T).norm() / h);
      wmax = std::max(wmax, RotVec(a.C, b.C).norm() / h);
    }
    EXPECT_LE(vmax, sc.max_speed * (1 + 1e-6) + 1e-9);
    EXPECT_LE(wmax, sc.max_yaw_rate * (1 + 1e-6) + 1e-9);
    if (sc.moving) {
      EXPECT_GT(vmax + wmax, 0.1);  // it does move
    } else {
      EXPECT_LT(vmax, 1e-12);
      EXPECT_LT(wmax, 1e-12);
    }
  }
}

TEST(MotionScenarios, CirclesAndFigureEightKeepTheirSpeedAndHeadAlongTheTangent) {
  const double h = 1e-5;
  for (const std::string n : {"circle_0.2", "circle_0.5", "circle_1.0", "figure_eight_0.5"}) {
    SCOPED_TRACE(n);
    const MotionScenario sc = Get(n);
    const bool eight = n == "figure_eight_0.5";
    double max_heading_err = 0;
    for (double t = 0.0123; t < sc.duration_s; t += 0.0517) {
      const Pose a = sc.trajectory(t - h), b = sc.trajectory(t + h), p = sc.trajectory(t);
      const Vec3 v = (b.T - a.T) / (2 * h);
      EXPECT_NEAR(v.norm(), sc.max_speed, 1e-6 * sc.max_speed);
      EXPECT_NEAR(v.z(), 0.0, 1e-9);
      // Body X axis against the direction of motion, in the horizontal plane.
      const Vec3 x = p.C.col(0);
      const double err = std::fabs(WrapPi(std::atan2(x.y(), x.x()) - std::atan2(v.y(), v.x())));
      max_heading_err = std::max(max_heading_err, err);
      EXPECT_NEAR(ToEuler(p.C).pitch, 1 * kDeg, 0.02 * kDeg);
    }
    if (eight) {
      EXPECT_LT(max_heading_err, 1e-3);  // along the tangent (pitch/roll tilt the body X axis by < 1e-4 rad)
    } else {
      EXPECT_NEAR(max_heading_err, 12 * kDeg, 0.2 * kDeg);  // the weave
    }
  }
  // The figure eight is periodic: back at the start after one loop.
  const FigureEight f(Vec3(2.2, 3.2, 1.2), 0.75, 2.2, 0.5, 0, 0);
  EXPECT_NEAR((f(f.loop_s).T - f(0).T).norm(), 0.0, 1e-9);
  EXPECT_NEAR(f.Phase(f.loop_s), kTwoPi, 1e-9);
  EXPECT_NEAR(f.Phase(f.loop_s - 1e-9), kTwoPi, 1e-8);
}

TEST(MotionScenarios, StopAndGoHasItsSpeedRampsAndStops) {
  const StopAndGo s;
  const double h = 1e-4;
  double vmax = 0, amax = 0, stopped = 0, covered_max = 0;
  for (double t = h; t < 25; t += h) {
    const double v = (s.Distance(t + h) - s.Distance(t - h)) / (2 * h);
    const double a = (s.Distance(t + h) - 2 * s.Distance(t) + s.Distance(t - h)) / (h * h);
    vmax = std::max(vmax, std::fabs(v));
    amax = std::max(amax, std::fabs(a));
    if (std::fabs(v) < 1e-9) stopped += h;
    covered_max = std::max(covered_max, s.Distance(t));
  }
  EXPECT_NEAR(vmax, 1.0, 1e-6);
  EXPECT_LE(amax, 1.0 + 1e-3);
  EXPECT_GT(amax, 0.99);
  EXPECT_NEAR(covered_max, 3.0, 1e-12);
  // Legs of 4 s (1 s ramp, 2 s cruise, 1 s ramp) and 2 s stops, after 1 s at the start:
  // in 25 s: 1 + 4 + 2 + 4 + 2 + 4 + 2 + 4 + 2 -> stopped 1 + 2 + 2 + 2 + 2 = 9 s.
  EXPECT_NEAR(stopped, 9.0, 0.01);
  EXPECT_NEAR(s.Distance(5.0), 3.0, 1e-12);
  EXPECT_NEAR(s.Distance(3.0), 1.5, 1e-12);
  EXPECT_NEAR(s.Distance(11.0), 0.0, 1e-12);
}

TEST(MotionScenarios, TurningInPlaceHasItsRate) {
  for (const std::string n : {"turn_30", "turn_90"}) {
    const MotionScenario sc = Get(n);
    const double rate = (n == "turn_30" ? 30 : 90) * kDeg;
    for (double t = 0.1; t < 10; t += 0.77) {
      const Pose a = sc.trajectory(t), b = sc.trajectory(t + 1e-3);
      EXPECT_NEAR((b.T - a.T).norm(), 0.0, 1e-15);
      const Vec3 w = RotVec(a.C, b.C) / 1e-3;
      EXPECT_NEAR(w.norm(), rate, 1e-9);
      EXPECT_GT(w.z(), 0.99 * rate);  // anticlockwise about the vertical
    }
  }
}

TEST(MotionScenarios, EventsJumpAndGap) {
  const auto& cal = test::RefCal();
  const MotionScenario j = Get("jump_circle_0.5");
  ASSERT_EQ(j.events.size(), 1u);
  const double tj = j.events[0].t_s;
  EXPECT_NEAR((j.trajectory(tj).T - j.trajectory(tj - 1e-6).T).norm(), 1.0, 1e-5);
  MotionScenario g = Get("gap_circle_0.5");
  const auto revs = SimulateScenario(g, cal, test::RefMap(), nullptr, 0);
  const int n = g.Revolutions(cal);
  EXPECT_EQ(static_cast<int>(revs.size()), n - 60);  // 2 s at 30 rev/s
  for (size_t k = 1; k < revs.size(); ++k) {
    const double dt = (revs[k].t0 - revs[k - 1].t0) * 1e-9;
    if (dt > 0.1) {
      EXPECT_NEAR(dt, 2.0 + cal.PeriodSeconds(), 1e-6);
    }
  }
}

// Noise-free: every hit of every scenario satisfies the plane equation at the
// pose of its own instant, and a frozen revolution reproduces the exact hits.
TEST(MotionScenarios, NoiseFreeHitsReproduceTheTruthThroughTheModel) {
  const auto& cal = test::RefCal();
  for (const auto& n : MotionScenarioNames()) {
    SCOPED_TRACE(n);
    const MotionScenario sc = Get(n);
    SimOptions so = sc.sim;
    so.sigma = 0;
    so.outlier_probability = 0;
    const auto revs = SimulateScenario(sc, cal, test::RefMap(), &so, 150);
    size_t hits = 0;
    for (const auto& rev : revs) {
      const double t_rev = (rev.t0 - so.start_ns) * 1e-9;
      EXPECT_LT((rev.truth.T - sc.trajectory(t_rev).T).norm(), 1e-9);  // t0 rounded to the ns
      for (const auto& h : rev.hits) {
        double th[2];
        std::string e;
        ASSERT_TRUE(TimingToAngles(h, cal.omega, &th[0], &th[1], &e)) << e;
        const Vec3 L = test::RefMap().Find(h.receiver_id)->p;
        for (int m = 0; m < 2; ++m) {
          const Pose at = sc.trajectory(t_rev + th[m] / cal.omega);
          // 1 ns rounding: omega * 0.5 ns * ~6 m = 6e-7 m.
          EXPECT_LT(std::fabs(PlaneResidual(cal.planes[m], th[m], at.ToBody(L))), 2e-6);
        }
        ++hits;
      }
    }
    EXPECT_GT(hits, 100u * 6 * (1 - so.dropout) * 0.8);
  }
  // Frozen: the hit angles are the exact ones of the strobe pose, to the 1 ns rounding.
  const MotionScenario sc = Get("circle_1.0");
  SimOptions so = sc.sim;
  so.sigma = 0;
  so.freeze_pose = true;
  for (const auto& rev : SimulateScenario(sc, cal, test::RefMap(), &so, 30)) {
    const auto exact = ExactHits(cal, test::RefMap(), rev.truth);
    ASSERT_EQ(exact.size(), rev.hits.size());
    for (size_t i = 0; i < exact.size(); ++i) {
      double th[2];
      std::string e;
      ASSERT_TRUE(TimingToAngles(rev.hits[i], cal.omega, &th[0], &th[1], &e));
      for (int m = 0; m < 2; ++m) EXPECT_LT(std::fabs(WrapPi(th[m] - exact[i].theta[m])), cal.omega * 0.51e-9);
    }
  }
}

TEST(MotionScenarios, HitsAcrossTheStrobeBelongToTheLatestStrobe) {
  // Turning anticlockwise at 90 deg/s, a receiver is swept slightly more than
  // once per revolution: now and then a plane hits twice in one revolution
  // (reported twice); turning clockwise, now and then not at all (left out).
  const auto& cal = test::RefCal();
  for (double rate : {90 * kDeg, -90 * kDeg}) {
    TurnInPlace t;
    t.rate = rate;
    SimOptions so;
    so.sigma = 0;
    so.hits_across_strobe = true;
    Simulator sim(cal, test::RefMap(), so);
    const auto revs = sim.Run(t, 240);  // 8 s: two turns
    int doubles = 0, missing = 0;
    for (const auto& r : revs) {
      doubles += r.crossing_double;
      missing += r.crossing_missing;
      for (const auto& h : r.hits) {
        double th[2];
        std::string e;
        ASSERT_TRUE(TimingToAngles(h, cal.omega, &th[0], &th[1], &e)) << e;
        const double t_rev = (r.t0 - so.start_ns) * 1e-9;
        for (int m = 0; m < 2; ++m) {
          const Pose at = t(t_rev + th[m] / cal.omega);
          EXPECT_LT(std::fabs(PlaneResidual(cal.planes[m], th[m], at.ToBody(test::RefMap().Find(h.receiver_id)->p))),
                    2e-6);
        }
      }
    }
    // 6 receivers x 2 planes x 2 turns: each hit crosses the strobe once per turn.
    if (rate > 0) {
      EXPECT_GE(doubles, 12);
      EXPECT_EQ(missing, 0);
    } else {
      EXPECT_GE(missing, 12);
      EXPECT_EQ(doubles, 0);
    }
    // Off: one hit per plane and receiver, never a double; a hit carried past
    // the end of the revolution is left out.
    so.hits_across_strobe = false;
    Simulator legacy(cal, test::RefMap(), so);
    for (const auto& r : legacy.Run(t, 240)) {
      EXPECT_EQ(r.crossing_double, 0);
      for (size_t i = 1; i < r.hits.size(); ++i) EXPECT_NE(r.hits[i].receiver_id, r.hits[i - 1].receiver_id);
    }
  }
  EXPECT_TRUE(MotionScenario().sim.hits_across_strobe == false);
  MotionScenario sc;
  ASSERT_TRUE(MakeMotionScenario("circle_0.5", &sc, nullptr));
  EXPECT_TRUE(sc.sim.hits_across_strobe);
}

TEST(MotionScenarios, DirtyClassHasItsOutliersAndMissingReceivers) {
  const auto& cal = test::RefCal();
  const MotionScenario sc = Get("dirty_circle_0.5");
  const auto revs = SimulateScenario(sc, cal, test::RefMap(), nullptr, 600);
  SimOptions clean = sc.sim;
  clean.outlier_probability = 0;
  clean.dropout = 0;
  const auto ref = SimulateScenario(sc, cal, test::RefMap(), &clean, 600);
  size_t hits = 0, ref_hits = 0;
  int outliers = 0;
  for (const auto& r : revs) hits += r.hits.size(), outliers += r.outliers;
  for (const auto& r : ref) ref_hits += r.hits.size();
  EXPECT_NEAR(1.0 - static_cast<double>(hits) / ref_hits, 0.10, 0.02);
  EXPECT_NEAR(outliers / (2.0 * hits), 0.05, 0.01);
}

}  // namespace
}  // namespace lps
