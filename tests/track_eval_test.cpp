// Tracking evaluation.
//
// TrackEval.*: the harness itself (exact error convention, NEES, event
// indices), against today's default chain; run by default.
// TrackingAcceptance.*: the acceptance numbers per class, CI-sized,
// fixed seeds, against whatever estimator the default configuration's
// Pipeline runs. They fail against the single-revolution chain; ctest runs
// them only when configured with -DLPS_TRACKING_ACCEPTANCE=ON (label
// tracking_acceptance). Run by hand:
//   build/bin/track_eval_test --gtest_filter='TrackingAcceptance.*'
#include "test_util.h"

#include <lps/model.h>
#include <lps/motion_scenarios.h>
#include <lps/track_eval.h>

namespace lps {
namespace {

MotionScenario Get(const std::string& name) { return test::MotionScenarioByName(name); }

TrackEvalResult Eval(const std::string& name, int revolutions, bool noise_free = true, bool records = false) {
  TrackEvalOptions o;
  o.revolutions = revolutions;
  o.noise_free_pass = noise_free;
  o.keep_records = records;
  TrackEvalResult r;
  std::string e;
  EXPECT_TRUE(EvaluateTracking(test::Plugins(), test::ReferenceConfig(), Get(name), o, &r, &e)) << e;
  return r;
}

TEST(TrackEval, PoseErrorIsTheRotationAboutTheFixedNavigationAxes) {
  // C_est = Exp([r]x) C_true (lps/types.h): the error's rotation part is r exactly.
  Pose truth;
  truth.T = Vec3(2, 3, 1);
  truth.C = HeadingPitchRoll(0.7, 0.1, -0.05);
  const Vec3 r(1e-3, -2e-3, 0.5e-3), dp(1e-3, 2e-3, -3e-3);
  Pose est;
  est.T = truth.T + dp;
  est.C = Eigen::AngleAxisd(r.norm(), r.normalized()).toRotationMatrix() * truth.C;
  const Vec6 e = PoseError(est, truth);
  EXPECT_LT((e.head<3>() - dp).norm(), 1e-15);
  EXPECT_LT((e.tail<3>() - r).norm(), 1e-15);
  // Not the body-frame perturbation C_true Exp([r]x), which differs at this attitude.
  Pose body = est;
  body.C = truth.C * Eigen::AngleAxisd(r.norm(), r.normalized()).toRotationMatrix();
  EXPECT_GT((PoseError(body, truth).tail<3>() - r).norm(), 1e-4);
  EXPECT_LT(PoseError(truth, truth).norm(), 1e-15);
}

TEST(TrackEval, OptionsAreValidated) {
  TrackEvalOptions o;
  std::string e;
  EXPECT_TRUE(o.IsValid(&e));
  o.warmup_s = -1;
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("warmup_s"), std::string::npos);
  TrackEvalResult r;
  o = TrackEvalOptions();
  o.transmitter_index = 5;
  EXPECT_FALSE(EvaluateTracking(test::Plugins(), test::ReferenceConfig(), Get("static"), o, &r, &e));
  EXPECT_NE(e.find("transmitter"), std::string::npos);
}

// Standing still, the single-revolution maximum-likelihood chain with the
// frozen model (ml_refine motion: none) is at the bound with an honest
// covariance: the harness must find ratio ~1 and NEES ~6, which checks the
// bound, the NEES and the error convention together.
TEST(TrackEval, StandingStillTheFrozenModelChainIsAtTheBound) {
  Config cfg = test::ReferenceConfig();
  cfg.tracking.estimator = TrackingOptions::Estimator::kChain;  // the single-revolution chain itself
  SolverOptions ml("ml_refine");
  ml.Set("motion", "none");
  cfg.transmitters.at(0).solver_options["ml_refine"] = ml;
  TrackEvalOptions o;
  o.revolutions = 630;
  o.keep_records = true;
  TrackEvalResult r;
  std::string e;
  ASSERT_TRUE(EvaluateTracking(test::Plugins(), cfg, Get("static"), o, &r, &e)) << e;
  EXPECT_EQ(r.chain, "closed_form_3pt>ml_refine");
  EXPECT_EQ(r.revolutions, 630);
  EXPECT_EQ(r.scored, 600);  // 1 s warm-up at 30 rev/s
  EXPECT_EQ(r.ok, 600);
  // 600 revolutions: the RMSE ratio is within ~4 % of its mean, the mean NEES within ~0.15 of 6.
  EXPECT_NEAR(r.pos_ratio, 1.0, 0.1);
  EXPECT_NEAR(r.rot_ratio, 1.0, 0.1);
  // One geometry: the per-revolution ratios equal the others.
  EXPECT_NEAR(r.pos_ratio_per_rev, r.pos_ratio, 0.01);
  EXPECT_NEAR(r.rot_ratio_per_rev, r.rot_ratio, 0.01);
  EXPECT_NEAR(r.mean_nees, 6.0, 0.6);
  EXPECT_LE(r.gate_fraction, 0.01);
  EXPECT_EQ(r.wrong, 0);
  EXPECT_EQ(r.no_covariance, 0);
  EXPECT_EQ(r.first_ok, 0);
  EXPECT_LT(r.noise_free_pos_rms_mm, 0.02);  // exact model at rest, to the 1 ns timing resolution
  ASSERT_EQ(r.records.size(), 630u);
  // The CRB of 6 receivers at this pose, ~0.35 mm at 2".
  EXPECT_GT(r.pos_crb_m, 0.1e-3);
  EXPECT_LT(r.pos_crb_m, 1e-3);
  // Each record's NEES is e^T P^-1 e of its own error and covariance.
  const TrackRecord& k = r.records[100];
  EXPECT_NEAR(k.nees, k.error.dot(k.covariance.ldlt().solve(k.error)), 1e-9 * k.nees);
}

// Today's default chain (motion: joint) while moving: the covariance is far
// too small (as the chain once was); the harness must see it.
TEST(TrackEval, MovingTheDefaultSingleRevolutionChainIsOverconfident) {
  Config cfg = test::ReferenceConfig();
  cfg.tracking.estimator = TrackingOptions::Estimator::kChain;  // the chain, not the default tracker
  TrackEvalOptions o;
  o.revolutions = 300;
  o.noise_free_pass = false;
  TrackEvalResult r;
  std::string e;
  ASSERT_TRUE(EvaluateTracking(test::Plugins(), cfg, Get("circle_0.5"), o, &r, &e)) << e;
  EXPECT_GT(r.mean_nees, 20.0);
  EXPECT_GT(r.gate_fraction, 0.2);
}

TEST(TrackEval, EventsAreLocatedAndTheirFirstOkPoseCounted) {
  const TrackEvalResult g = Eval("gap_circle_0.5", 0, false);
  ASSERT_EQ(g.events.size(), 1u);
  EXPECT_EQ(g.revolutions, 360 - 60);
  EXPECT_GE(g.events[0].first_ok, 0);
  const TrackEvalResult c = Eval("cold_start_circle_0.5", 200, false, true);
  ASSERT_EQ(c.events.size(), 1u);
  EXPECT_GE(c.events[0].first_ok, 0);
  EXPECT_EQ(c.events[0].type, ScenarioEventType::kColdStart);
}

// ---- Acceptance (off by default; see the file comment) ----

struct Bounds {
  double ratio = 1.5;
  double ok = 0.98;
};

void ExpectMustHold(const TrackEvalResult& r, const Bounds& b) {
  SCOPED_TRACE(r.scenario + " via " + r.chain);
  EXPECT_LE(r.pos_ratio, b.ratio);
  EXPECT_LE(r.rot_ratio, b.ratio);
  EXPECT_LE(r.pos_ratio_per_rev, b.ratio);
  EXPECT_LE(r.rot_ratio_per_rev, b.ratio);
  EXPECT_GE(r.mean_nees, 4.5);
  EXPECT_LE(r.mean_nees, 8.0);
  EXPECT_LE(r.gate_fraction, 0.01);
  EXPECT_EQ(r.wrong, 0);
  EXPECT_GE(r.ok_fraction, b.ok);
  EXPECT_GE(r.noise_free_pos_rms_mm, 0.0);  // some OK pose noise-free
  EXPECT_LE(r.noise_free_pos_rms_mm, 0.05);
  EXPECT_EQ(r.no_covariance, 0);
  for (const auto& e : r.events) {
    EXPECT_GE(e.first_ok, 0) << ToString(e.type);
    EXPECT_LE(e.first_ok, 3) << ToString(e.type);
    EXPECT_FALSE(e.first_ok_wrong) << ToString(e.type);
  }
}

// The acceptance bounds for the class: ratio <= 1.1 at rest, 1.5 moving; OK >= 95 % dirty, 98 % otherwise.
void Accept(const std::string& name, int revolutions) {
  const MotionScenario sc = Get(name);
  ExpectMustHold(Eval(name, revolutions), {sc.moving ? 1.5 : 1.1, sc.dirty ? 0.95 : 0.98});
}

TEST(TrackingAcceptance, StandingStill) { Accept("static", 330); }
TEST(TrackingAcceptance, Circle02) { Accept("circle_0.2", 450); }
TEST(TrackingAcceptance, Circle05) { Accept("circle_0.5", 450); }
TEST(TrackingAcceptance, Circle10) { Accept("circle_1.0", 450); }
TEST(TrackingAcceptance, FigureEight) { Accept("figure_eight_0.5", 450); }
TEST(TrackingAcceptance, StopAndGo) { Accept("stop_and_go", 0); }  // the whole 25 s: 4 cycles of 4 steps
TEST(TrackingAcceptance, Turn30) { Accept("turn_30", 450); }
TEST(TrackingAcceptance, Turn90) { Accept("turn_90", 450); }
TEST(TrackingAcceptance, DirtyCircle) { Accept("dirty_circle_0.5", 450); }
TEST(TrackingAcceptance, Blocked10) { Accept("blocked10_circle_0.5", 450); }
TEST(TrackingAcceptance, Blocked20) { Accept("blocked20_circle_0.5", 450); }
TEST(TrackingAcceptance, Gap) { Accept("gap_circle_0.5", 0); }
TEST(TrackingAcceptance, Jump) { Accept("jump_circle_0.5", 0); }
TEST(TrackingAcceptance, ColdStart) { Accept("cold_start_circle_0.5", 0); }

// The classes that were hardest to get right, again with 6 other seeds each
// (the whole scenario): each run on its own within the bounds. Stop-and-go:
// acceleration steps of 1 m/s^2 (the acceleration-step manoeuvre model);
// dirty: a seed pose spoiled by an outlier once started a track that followed
// a wrong pose with a subset of the hits, 0.64 m off (the unexplained-
// revolution rule); jump: the first poses of a new track were overconfident,
// 8 of 28 outside the gate (the young-track batch fit).
TEST(TrackingAcceptance, HardClassesOverSeeds) {
  for (const char* name : {"stop_and_go", "dirty_circle_0.5", "jump_circle_0.5"}) {
    for (int k = 1; k <= 6; ++k) {
      MotionScenario sc = Get(name);
      sc.sim.seed += 1000 * k;
      TrackEvalOptions o;
      o.noise_free_pass = false;
      TrackEvalResult r;
      std::string e;
      ASSERT_TRUE(EvaluateTracking(test::Plugins(), test::ReferenceConfig(), sc, o, &r, &e)) << e;
      SCOPED_TRACE(std::string(name) + " seed +" + std::to_string(1000 * k));
      EXPECT_LE(r.gate_fraction, 0.01);
      EXPECT_GE(r.mean_nees, 4.5);
      EXPECT_LE(r.mean_nees, 8.0);
      EXPECT_EQ(r.wrong, 0);
      EXPECT_GE(r.ok_fraction, sc.dirty ? 0.95 : 0.98);
      EXPECT_LE(r.pos_ratio_per_rev, 1.5);
    }
  }
}

// Angular-rate input: a 200 Hz body-frame gyro, 0.002 rad/s white noise,
// no bias. Rotation error drops by about a fifth (measured: rotation ratio
// 0.65 -> 0.51 on the circles, docs/tracking.md), position a little, and the
// covariance stays honest; noise-free, the gyro rows are exact too.
TEST(TrackingAcceptance, GyroImprovesRotationAndStaysHonest) {
  for (const char* name : {"circle_0.5", "stop_and_go", "turn_90"}) {
    double without = 0, with = 0;
    for (int g = 0; g < 2; ++g) {
      for (int k = 0; k < 2; ++k) {
        MotionScenario sc = Get(name);
        sc.sim.seed += 1000 * k;
        TrackEvalOptions o;
        o.noise_free_pass = k == 0;
        if (g) o.gyro_rate_hz = 200;
        TrackEvalResult r;
        std::string e;
        ASSERT_TRUE(EvaluateTracking(test::Plugins(), test::ReferenceConfig(), sc, o, &r, &e)) << e;
        SCOPED_TRACE(std::string(name) + (g ? " with" : " without") + " gyro, seed +" + std::to_string(1000 * k));
        (g ? with : without) += r.rot_ratio_per_rev / 2;
        if (!g) continue;
        EXPECT_GE(r.mean_nees, 4.5);
        EXPECT_LE(r.mean_nees, 8.0);
        EXPECT_LE(r.gate_fraction, 0.01);
        EXPECT_EQ(r.wrong, 0);
        EXPECT_GE(r.ok_fraction, 0.98);
        if (k == 0) {
          EXPECT_GE(r.noise_free_pos_rms_mm, 0.0);
          EXPECT_LE(r.noise_free_pos_rms_mm, 0.05);
        }
      }
    }
    EXPECT_LT(with, 0.85 * without) << name;
  }
}

// After a re-initialisation the first OK poses carry an honest covariance:
// over 20 seeds of the 1 m jump, the poses 2 and 3 revolutions after the
// event (the first ones that can be OK) are inside the 99.9 % gate but for
// chance (expected 0.04 of 40; before the young-track batch fit: 10 of 57).
TEST(TrackingAcceptance, FirstPosesOfANewTrackAreHonest) {
  int n = 0, outside = 0;
  double nees = 0;
  for (int k = 0; k < 20; ++k) {
    MotionScenario sc = Get("jump_circle_0.5");
    sc.sim.seed += 1000 * k;
    TrackEvalOptions o;
    o.noise_free_pass = false;
    o.keep_records = true;
    TrackEvalResult r;
    std::string e;
    ASSERT_TRUE(EvaluateTracking(test::Plugins(), test::ReferenceConfig(), sc, o, &r, &e)) << e;
    ASSERT_EQ(r.events.size(), 1u);
    size_t ev = r.records.size();
    for (size_t i = 0; i < r.records.size(); ++i)
      if (std::fabs(r.records[i].t_s - r.events[0].t_s) < 1e-6) ev = i;
    ASSERT_LT(ev + 3, r.records.size());
    for (size_t d = 2; d <= 3; ++d) {
      const TrackRecord& x = r.records[ev + d];
      if (x.status != SolveStatus::OK) continue;
      ++n;
      nees += x.nees;
      outside += x.nees > kChi2Gate6Dof999;
    }
  }
  EXPECT_GE(n, 36);
  EXPECT_LE(outside, 1);
  EXPECT_LT(nees / n, 9.0);
}

}  // namespace
}  // namespace lps
