// Pipeline: chains, fallback, tracking (wMPS eq. 30), the residual flag.
#include "test_util.h"

#include <lps/model.h>
#include <lps/timing.h>

namespace lps {
namespace {

std::unique_ptr<Pipeline> Make(const std::vector<std::string>& chain, Config* cfg_out = nullptr) {
  Config cfg = test::ReferenceConfig();
  cfg.tracking.estimator = TrackingOptions::Estimator::kChain;  // these tests are about the chain
  cfg.transmitters[0].chain = chain;
  std::string e;
  auto p = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  EXPECT_TRUE(p) << e;
  if (cfg_out) *cfg_out = cfg;
  return p;
}

std::vector<Observation> ToObs(const SimRevolution& rev) { return test::ObservationsFromHits(rev.hits); }

TEST(Pipeline, ChainStringAndStagesRun) {
  auto p = Make({"closed_form_3pt", "closed_form_3pt"});
  ASSERT_TRUE(p);
  EXPECT_EQ(p->ChainString(), "closed_form_3pt>closed_form_3pt");
  const Pose truth = Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1));
  const auto obs = test::ObservationsAt(truth);
  SolveResult r;
  std::string stages;
  ASSERT_EQ(p->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega, 0.0, &r, &stages),
            SolveStatus::OK)
      << r.message;
  EXPECT_EQ(stages, "closed_form_3pt>closed_form_3pt");
  EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6);
  EXPECT_GT(r.solve_ns, 0);
  EXPECT_TRUE(r.has_covariance);
}

TEST(Pipeline, FailedStageFallsThroughAndIsReported) {
  // Two receivers: every stage fails with INSUFFICIENT_RECEIVERS, the first failure is kept.
  auto p = Make({"closed_form_3pt", "closed_form_3pt"});
  const auto obs = test::ObservationsAt(Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1)));
  SolveResult r;
  std::string stages;
  EXPECT_EQ(p->Solve(obs.data(), 2, test::RefCal().omega, 0.0, &r, &stages), SolveStatus::INSUFFICIENT_RECEIVERS);
  EXPECT_EQ(stages, "closed_form_3pt!INSUFFICIENT_RECEIVERS>closed_form_3pt!INSUFFICIENT_RECEIVERS");
  EXPECT_FALSE(r.message.empty());
}

TEST(Pipeline, TrackingPriorDisambiguatesThreeReceivers) {
  // Three receivers admit several exact poses; the tracked pose of the
  // previous revolution (within max_age_s) picks the right one.
  auto p = Make({"closed_form_3pt"});
  std::mt19937_64 rng(17);
  int ambiguous_without = 0, checked = 0;
  for (int k = 0; k < 100 && checked < 30; ++k) {
    const Pose truth = RandomPose(rng);
    auto all = test::ObservationsAt(truth);
    if (all.size() != 6) continue;
    std::vector<Observation> three = {all[0], all[2], all[5]};
    p->ResetTracking();
    SolveResult r;
    std::string st;
    if (p->Solve(three.data(), 3, test::RefCal().omega, 0.0, &r, &st) == SolveStatus::AMBIGUOUS) ++ambiguous_without;
    // Six receivers first (unique), then three 1/30 s later: tracking resolves.
    p->ResetTracking();
    ASSERT_EQ(p->Solve(all.data(), 6, test::RefCal().omega, 0.0, &r, &st), SolveStatus::OK);
    ASSERT_EQ(p->Solve(three.data(), 3, test::RefCal().omega, 1.0 / 30, &r, &st), SolveStatus::OK) << r.message;
    EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6);
    // Too old a track (> max_age_s) is not used.
    const SolveStatus late = p->Solve(three.data(), 3, test::RefCal().omega, 10.0, &r, &st);
    EXPECT_TRUE(late == SolveStatus::AMBIGUOUS || (late == SolveStatus::OK && (r.pose.T - truth.T).norm() < 1e-6));
    ++checked;
  }
  EXPECT_EQ(checked, 30);
  EXPECT_GT(ambiguous_without, 0);
}

TEST(Pipeline, HighResidualIsFlaggedWithThePoseKept) {
  // One receiver's timing is off by 2 mrad (~400 sigma): the pose is kept
  // and flagged HIGH_RESIDUAL.
  auto p = Make({"closed_form_3pt"});
  const Pose truth = Pose::FromQuaternion(Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Vec3::UnitZ())), Vec3(2, 3, 1));
  auto obs = test::ObservationsAt(truth);
  obs[3].theta[0] += 2e-3;
  SolveResult r;
  std::string st;
  const SolveStatus s = p->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega, 0.0, &r, &st);
  EXPECT_EQ(s, SolveStatus::HIGH_RESIDUAL) << r.message;
  EXPECT_TRUE(HasPose(s));
  EXPECT_GT(r.rms_residual_rad, 5 * test::RefCal().sigma);
  EXPECT_NE(r.message.find("sigma"), std::string::npos) << r.message;
}

TEST(Pipeline, DefaultChainOnAMovingTransmitter) {
  // The reference configuration's chain (closed_form_3pt > ml_refine, joint
  // yaw rate) on a transmitter moving at 0.2 m/s with ~20 deg/s of yaw rate.
  Config cfg = test::ReferenceConfig();
  cfg.tracking.estimator = TrackingOptions::Estimator::kChain;
  std::string e;
  auto p = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  if (!p) GTEST_FAIL() << e;
  SimOptions so;
  so.seed = 5;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  const auto revs = sim.Run(CircleWeave{}, 150);
  int ok = 0;
  double ss = 0;
  int n = 0;
  double worst = 0;
  for (const auto& rev : revs) {
    const auto obs = ToObs(rev);
    SolveResult r;
    std::string st;
    const SolveStatus s = p->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega,
                                   (rev.t0 - so.start_ns) * 1e-9, &r, &st);
    ok += s == SolveStatus::OK;
    if (rev.sweep >= 10 && HasPose(s)) {
      const double d = (r.pose.T - rev.truth.T).norm();
      ss += d * d;
      ++n;
      worst = std::max(worst, d);
    }
  }
  EXPECT_GE(ok, 140);
  ASSERT_GT(n, 130);
  EXPECT_LT(std::sqrt(ss / n), 2e-3) << "position RMS after ten revolutions of tracking";
  EXPECT_LT(worst, 1e-2);
}

TEST(Pipeline, RefineOnlyWhenTrackedMatchesTheFullChain) {
  // tracking.refine_only_when_tracked: on tracked revolutions only ml_refine
  // runs, from the tracked prediction; the poses must match the full chain's
  // (the same maximum-likelihood optimum), and the chain must still run where
  // there is no twist yet (the first revolutions) or the refinement fails.
  Config full = test::ReferenceConfig();
  full.tracking.estimator = TrackingOptions::Estimator::kChain;
  Config fast = full;
  fast.tracking.refine_only_when_tracked = true;
  std::string e;
  auto pf = Pipeline::Create(test::Plugins(), full.transmitters[0], full, &e);
  ASSERT_TRUE(pf) << e;
  auto pr = Pipeline::Create(test::Plugins(), fast.transmitters[0], fast, &e);
  ASSERT_TRUE(pr) << e;
  SimOptions so;
  so.seed = 11;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  const auto revs = sim.Run(CircleWeave{}, 150);
  int refine_only = 0, full_chain = 0, ok_full = 0, ok_fast = 0;
  double worst_diff = 0;
  for (const auto& rev : revs) {
    const auto obs = ToObs(rev);
    const double t = (rev.t0 - so.start_ns) * 1e-9;
    SolveResult a, b;
    std::string sa, sb;
    const SolveStatus s1 = pf->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega, t, &a, &sa);
    const SolveStatus s2 = pr->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega, t, &b, &sb);
    ok_full += s1 == SolveStatus::OK;
    ok_fast += s2 == SolveStatus::OK;
    if (sb == "ml_refine") {
      ++refine_only;
      EXPECT_EQ(s2, SolveStatus::OK) << rev.sweep;  // only an OK refinement skips the chain
    } else {
      ++full_chain;
      EXPECT_EQ(sb.rfind("closed_form_3pt", 0), 0u) << rev.sweep << ": " << sb;
    }
    if (rev.sweep < 2) {
      EXPECT_NE(sb, "ml_refine") << "no twist before two tracked revolutions";
    }
    if (rev.sweep >= 10 && s1 == SolveStatus::OK && s2 == SolveStatus::OK)
      worst_diff = std::max(worst_diff, (a.pose.T - b.pose.T).norm());
  }
  EXPECT_GT(refine_only, 120);
  EXPECT_GE(full_chain, 2);
  EXPECT_GE(ok_fast, ok_full - 2);
  EXPECT_LT(worst_diff, 1e-4) << "metres between the two pipelines' poses";
}

TEST(Pipeline, DefaultIsTheTrackerSeededByTheChain) {
  // The reference configuration: estimator tracker. The first revolution runs
  // the chain to start the track; the next ones only the tracker, which
  // reports the twist and the hits it rejected.
  const Config& cfg = test::ReferenceConfig();
  ASSERT_EQ(cfg.tracking.estimator, TrackingOptions::Estimator::kTracker);
  std::string e;
  auto p = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  ASSERT_TRUE(p) << e;
  ASSERT_NE(p->tracker(), nullptr);
  SimOptions so;
  so.seed = 21;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  const auto revs = sim.Run(CircleWeave{}, 90);
  int ok = 0;
  double worst = 0;
  for (const auto& rev : revs) {
    auto obs = ToObs(rev);
    if (rev.sweep == 60) {
      obs[2].theta[0] = WrapTwoPi(obs[2].theta[0] + 1e-3);  // ~100 sigma: gated and counted
    }
    if (rev.sweep == 70) obs.push_back(obs[1]);  // a receiver twice in one revolution (across the strobe) is fine
    SolveResult r;
    std::string st;
    const SolveStatus s = p->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega,
                                   (rev.t0 - so.start_ns) * 1e-9, &r, &st);
    if (rev.sweep == 0) {
      // The chain seeds (its closed form may be flagged while moving: frozen pose).
      EXPECT_EQ(st.rfind("closed_form_3pt", 0), 0u) << st;
      EXPECT_NE(st.find(">ml_refine>tracker(init)"), std::string::npos) << st;
      EXPECT_NE(s, SolveStatus::OK) << "a first revolution does not know the motion yet";
    } else {
      EXPECT_EQ(st, "tracker") << rev.sweep << ": " << r.message;
    }
    if (rev.sweep == 60) {
      EXPECT_GE(r.hits_rejected, 1);
    }
    if (s == SolveStatus::OK) {
      ++ok;
      EXPECT_TRUE(r.has_twist);
      EXPECT_TRUE(r.has_covariance);
      worst = std::max(worst, (r.pose.T - rev.truth.T).norm());
    }
  }
  EXPECT_GE(ok, 87);
  EXPECT_LT(worst, 2e-3);
}

TEST(Pipeline, TrackerReinitialisesAfterResetTracking) {
  const Config& cfg = test::ReferenceConfig();
  std::string e;
  auto p = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  ASSERT_TRUE(p) << e;
  const auto obs = test::ObservationsAt(Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1)));
  SolveResult r;
  std::string st;
  p->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega, 0.0, &r, &st);
  p->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega, 1.0 / 30, &r, &st);
  EXPECT_EQ(st, "tracker");
  p->ResetTracking();
  p->Solve(obs.data(), static_cast<int>(obs.size()), test::RefCal().omega, 2.0 / 30, &r, &st);
  EXPECT_EQ(st, "closed_form_3pt>ml_refine>tracker(init)");
}

}  // namespace
}  // namespace lps
