// The wMPS §III-B solvers (linear_lsq, penalty_lm, ipopt_so3): noise-free
// round trips, accuracy against the Cramér-Rao bound at 2", golden static
// revolutions, statuses; then per-solver specifics.
#include "test_util.h"

#include <lps/csv.h>
#include <lps/model.h>
#include <lps/timing.h>

#include <cmath>
#include <cstdio>
#include <random>

namespace lps {
namespace {

using test::RefCal;
using test::RefMap;

struct SolverCase {
  const char* name;
  int noise_free_poses;  // noise-free round trips
  int noise_trials;      // Monte Carlo trials at 2"
  double max_ratio;      // asserted bound on position RMSE / CRB at 2"
  double golden_max_m;   // asserted worst position error on the golden static revolutions
};

// Position RMSE / CRB bounds. penalty_lm and ipopt_so3 minimise the paper's
// algebraic plane residuals over rigid poses: on the reference layout that
// optimum sits ~13% above the bound in position, so 1.25.
// linear_lsq is far off the bound on this layout, for two measured reasons:
// its body points stay on the noisy body lines (ranges fitted to the
// distances only), 1.4 mm RMS per point at 2" (a rigid Kabsch fit of those
// points would already be 5.9x the bound); and the linear fit of all 12
// entries of [C T] (eq. 18) is conditioned by the thin landmark layout
// (s_min/s_max = 0.044 for the six reference landmarks), which takes it to
// 14x. The bound asserted (20) guards against getting worse.
const SolverCase kCases[] = {
    {"linear_lsq", 1000, 4000, 20.0, 1e-4},
    {"penalty_lm", 1000, 2000, 1.25, 1e-5},
    {"ipopt_so3", 1000, 1000, 1.25, 1e-5},
};

class WmpsSolver : public ::testing::TestWithParam<SolverCase> {};

std::string CaseName(const ::testing::TestParamInfo<SolverCase>& i) { return i.param.name; }

// Exact hit angles plus a seeded Gaussian perturbation, wrapped to [0, 2pi).
std::vector<Observation> Noisy(std::vector<Observation> obs, double sigma, std::mt19937_64& rng) {
  std::normal_distribution<double> nd(0.0, sigma);
  for (auto& o : obs)
    for (double& t : o.theta) t = WrapTwoPi(t + nd(rng));
  return obs;
}

// Trace of the position block of the CRB at `truth` for these receivers.
void CrbTraces(const Pose& truth, const std::vector<Observation>& obs, double sigma, double* pos, double* rot) {
  std::vector<Vec3> pts;
  for (const auto& o : obs) pts.push_back(o.landmark);
  Mat6 cov;
  ASSERT_TRUE(PoseCovariance(RefCal(), truth, pts.data(), static_cast<int>(pts.size()), sigma, &cov));
  *pos = cov.topLeftCorner<3, 3>().trace();
  *rot = cov.bottomRightCorner<3, 3>().trace();
}

TEST_P(WmpsSolver, NoiseFreeRoundTrip) {
  const SolverCase& c = GetParam();
  auto solver = test::MakeSolver(c.name);
  ASSERT_TRUE(solver);
  std::mt19937_64 rng(2024);
  double worst_t = 0, worst_r = 0;
  int tested = 0, skipped = 0;
  for (int k = 0; tested < c.noise_free_poses && k < 2 * c.noise_free_poses; ++k) {
    const Pose truth = RandomPose(rng);
    const auto obs = test::ObservationsAt(truth);
    if (obs.size() < 4) {  // linear_lsq's precondition; the same poses for every solver
      ++skipped;
      continue;
    }
    SolveResult r;
    ASSERT_EQ(solver->Solve(test::InputFor(obs), &r), SolveStatus::OK) << c.name << " pose " << k << ": " << r.message;
    worst_t = std::max(worst_t, (r.pose.T - truth.T).norm());
    worst_r = std::max(worst_r, RotationDistance(r.pose.C, truth.C));
    EXPECT_LT(r.rms_residual_rad, 1e-9);
    EXPECT_TRUE(r.has_covariance);
    EXPECT_EQ(r.receivers_used, static_cast<int>(obs.size()));
    ++tested;
  }
  std::printf("[%s] noise-free: %d poses, %d skipped (< 4 visible), worst %.3g m, %.3g rad\n", c.name, tested, skipped,
              worst_t, worst_r);
  EXPECT_EQ(tested, c.noise_free_poses);
  EXPECT_LT(skipped, c.noise_free_poses / 20);
  EXPECT_LT(worst_t, 1e-6) << "worst position error " << worst_t;
  EXPECT_LT(worst_r, 1e-6) << "worst rotation error " << worst_r;
}

TEST_P(WmpsSolver, AccuracyAgainstCramerRaoAt2Arcsec) {
  const SolverCase& c = GetParam();
  auto solver = test::MakeSolver(c.name);
  ASSERT_TRUE(solver);
  const double sigma = 2 * kArcsec;
  std::mt19937_64 rng(777);
  double se_t = 0, se_r = 0, crb_t = 0, crb_r = 0;
  int trials = 0, failed = 0;
  for (int k = 0; trials < c.noise_trials && k < 2 * c.noise_trials; ++k) {
    const Pose truth = RandomPose(rng);
    const auto exact = test::ObservationsAt(truth);
    if (exact.size() < 4) continue;
    const auto obs = Noisy(exact, sigma, rng);
    SolveResult r;
    if (solver->Solve(test::InputFor(obs), &r) != SolveStatus::OK) {
      ++failed;
      ADD_FAILURE() << c.name << " trial " << k << ": " << ToString(r.status) << " " << r.message;
      continue;
    }
    double pt, pr;
    CrbTraces(truth, obs, sigma, &pt, &pr);
    se_t += (r.pose.T - truth.T).squaredNorm();
    const double dr = RotationDistance(r.pose.C, truth.C);
    se_r += dr * dr;
    crb_t += pt;
    crb_r += pr;
    ++trials;
  }
  const double ratio_t = std::sqrt(se_t / crb_t), ratio_r = std::sqrt(se_r / crb_r);
  std::printf("[%s] sigma 2\": %d trials, position RMSE %.4f mm (CRB %.4f mm, ratio %.3f), rotation RMSE %.3g rad "
              "(CRB %.3g, ratio %.3f)\n",
              c.name, trials, 1e3 * std::sqrt(se_t / trials), 1e3 * std::sqrt(crb_t / trials), ratio_t,
              std::sqrt(se_r / trials), std::sqrt(crb_r / trials), ratio_r);
  EXPECT_EQ(failed, 0);
  EXPECT_EQ(trials, c.noise_trials);
  EXPECT_LT(ratio_t, c.max_ratio);
  // An unbiased estimator cannot beat the bound; 500+ trials estimate the
  // RMSE to a few percent.
  EXPECT_GT(ratio_t, 0.95);
  EXPECT_GT(ratio_r, 0.95);
}

TEST_P(WmpsSolver, SubsetsOfFourAndFiveReceivers) {
  // Every 4- and 5-receiver subset of the six at 2": statuses as the
  // preconditions say, and the errors of the OK poses measured against the bound.
  const SolverCase& c = GetParam();
  auto solver = test::MakeSolver(c.name);
  const bool linear = std::string(c.name) == "linear_lsq";
  std::mt19937_64 rng(1234);
  double se = 0, crb = 0;
  int ok = 0, degenerate = 0, trials = 0;
  for (int k = 0; k < 40; ++k) {
    const Pose truth = RandomPose(rng);
    const auto all = Noisy(test::ObservationsAt(truth), 2 * kArcsec, rng);
    if (all.size() != 6) continue;
    for (int mask = 0; mask < 64; ++mask) {
      const int bits = __builtin_popcount(mask);
      if (bits < 4 || bits > 5) continue;
      std::vector<Observation> obs;
      for (int i = 0; i < 6; ++i)
        if (mask & (1 << i)) obs.push_back(all[i]);
      ++trials;
      // Landmarks 2-5 are collinear to a few mm; with 6 they are coplanar.
      const bool line_only = (mask & 0b100001) == 0;                  // {2,3,4,5}
      const bool coplanar = line_only || (mask & 0b000001) == 0 || (mask & 0b100000) == 0;  // a line + one point
      SolveResult r;
      const SolveStatus st = solver->Solve(test::InputFor(obs), &r);
      if (linear ? coplanar : line_only) {
        EXPECT_EQ(st, SolveStatus::DEGENERATE_GEOMETRY) << c.name << " mask " << mask << ": " << r.message;
        ++degenerate;
        continue;
      }
      ASSERT_EQ(st, SolveStatus::OK) << c.name << " mask " << mask << ": " << r.message;
      double pt, pr;
      CrbTraces(truth, obs, 2 * kArcsec, &pt, &pr);
      se += (r.pose.T - truth.T).squaredNorm();
      crb += pt;
      ++ok;
    }
  }
  const double ratio = std::sqrt(se / crb);
  std::printf("[%s] 4/5-receiver subsets at 2\": %d trials, %d OK, %d degenerate, position RMSE/CRB %.3f\n", c.name,
              trials, ok, degenerate, ratio);
  EXPECT_GT(ok, trials / 3);
  // Subsets with a line and one point off it (e.g. 3, 4, 5, 6) are nearly
  // coplanar and have large bounds that the nonlinear estimators do not
  // follow exactly. Measured: ipopt_so3 0.88, linear_lsq 6.0 (non-coplanar
  // subsets only), penalty_lm 1.7: a flat set of body points can fold to
  // first order without changing its distances, so stage (a) leaves the fold
  // to the noisy plane residuals, and stage (b) aligns a slightly
  // non-congruent set (ipopt_so3, rigid by construction, does not). Only an
  // upper bound is asserted.
  EXPECT_LT(ratio, 2 * c.max_ratio);
}

TEST_P(WmpsSolver, GoldenStaticRevolutions) {
  const SolverCase& c = GetParam();
  test::GoldenRun golden;
  ASSERT_NO_FATAL_FAILURE(test::ReadGoldenRun("static", &golden));
  const auto& revs = golden.revs;
  const auto& truth = golden.truth;
  ASSERT_EQ(revs.size(), 20u);
  auto solver = test::MakeSolver(c.name);
  ASSERT_TRUE(solver);
  // Each timestamp is rounded to 1 ns, so theta_m = omega (t_m - t0) carries
  // the difference of two independent uniform(-0.5, 0.5) ns errors:
  // sigma_round = omega * 1 ns / sqrt(6) (7.7e-8 rad, 0.016"). The position
  // error of a least-squares solve is then about its RMSE/CRB ratio times
  // sqrt(trace CRB_pos(sigma_round)) -- about 1e-6 m with six receivers. The
  // tolerance is 4 of those (a 3-D error beyond 4 standard deviations of the
  // bound is practically impossible at 20 revolutions) times the ratio bound
  // asserted at 2" above.
  const double sigma_round = RefCal().omega * 1e-9 / std::sqrt(6.0);
  double worst_t = 0, worst_rel = 0;
  for (const auto& rev : revs) {
    const std::vector<Observation> obs = test::ObservationsFromHits(rev.hits);
    ASSERT_EQ(obs.size(), rev.hits.size());
    ASSERT_GE(obs.size(), 4u);
    SolveResult r;
    ASSERT_EQ(solver->Solve(test::InputFor(obs), &r), SolveStatus::OK) << r.message;
    const Pose& t = truth.at({rev.transmitter_id, rev.sweep});
    double pt, pr;
    CrbTraces(t, obs, sigma_round, &pt, &pr);
    const double et = (r.pose.T - t.T).norm(), er = RotationDistance(r.pose.C, t.C);
    EXPECT_LT(et, 4 * c.max_ratio * std::sqrt(pt)) << "sweep " << rev.sweep;
    EXPECT_LT(er, 4 * c.max_ratio * std::sqrt(pr)) << "sweep " << rev.sweep;
    worst_t = std::max(worst_t, et);
    worst_rel = std::max(worst_rel, et / std::sqrt(pt));
  }
  std::printf("[%s] golden static: worst position error %.3g m (%.2f x sqrt(tr CRB_pos) at 1-ns rounding)\n", c.name,
              worst_t, worst_rel);
  EXPECT_LT(worst_t, c.golden_max_m);
}

TEST_P(WmpsSolver, PriorGivesTheSameOptimum) {
  // wMPS eq. 30: starting from the previous pose instead of the P3P initial
  // value must not change the (unique) optimum.
  const SolverCase& c = GetParam();
  auto solver = test::MakeSolver(c.name);
  std::mt19937_64 rng(31);
  for (int k = 0; k < 50; ++k) {
    const Pose truth = RandomPose(rng);
    const auto obs = Noisy(test::ObservationsAt(truth), 2 * kArcsec, rng);
    if (obs.size() < 4) continue;
    auto in = test::InputFor(obs);
    SolveResult a, b;
    ASSERT_EQ(solver->Solve(in, &a), SolveStatus::OK) << a.message;
    Pose prior = truth;
    prior.T += Vec3(0.02, -0.015, 0.01);
    prior.C = Eigen::AngleAxisd(1 * kDeg, Vec3(1, -2, 3).normalized()).toRotationMatrix() * prior.C;
    in.prior = &prior;
    ASSERT_EQ(solver->Solve(in, &b), SolveStatus::OK) << b.message;
    EXPECT_LT((a.pose.T - b.pose.T).norm(), 1e-8) << k;
    EXPECT_LT(RotationDistance(a.pose.C, b.pose.C), 1e-8) << k;
  }
}

TEST_P(WmpsSolver, Statuses) {
  const SolverCase& c = GetParam();
  auto solver = test::MakeSolver(c.name);
  const Pose truth = Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1));
  const auto obs = test::ObservationsAt(truth);
  ASSERT_EQ(obs.size(), 6u);
  SolveResult r;
  std::vector<Observation> two = {obs[0], obs[5]};
  EXPECT_EQ(solver->Solve(test::InputFor(two), &r), SolveStatus::INSUFFICIENT_RECEIVERS);
  EXPECT_FALSE(r.message.empty());
  std::vector<Observation> none;
  EXPECT_EQ(solver->Solve(test::InputFor(none), &r), SolveStatus::INSUFFICIENT_RECEIVERS);
  auto bad = obs;
  bad[2].theta[1] = std::nan("");
  EXPECT_EQ(solver->Solve(test::InputFor(bad), &r), SolveStatus::INVALID_INPUT);
  EXPECT_NE(r.message.find("receiver 3"), std::string::npos) << r.message;
  bad = obs;
  bad[4].theta[0] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(solver->Solve(test::InputFor(bad), &r), SolveStatus::INVALID_INPUT);
  bad = obs;
  bad[1].receiver_id = bad[0].receiver_id;
  EXPECT_EQ(solver->Solve(test::InputFor(bad), &r), SolveStatus::INVALID_INPUT);
  SolveInput no_cal = test::InputFor(obs);
  no_cal.calib = nullptr;
  EXPECT_EQ(solver->Solve(no_cal, &r), SolveStatus::INVALID_INPUT);
  // A grossly wrong receiver (0.05 rad on one plane): no pose explains all six.
  bad = obs;
  bad[3].theta[0] = WrapTwoPi(bad[3].theta[0] + 0.05);
  EXPECT_EQ(solver->Solve(test::InputFor(bad), &r), SolveStatus::NOT_CONVERGED) << r.message;
  EXPECT_FALSE(r.message.empty());
  // The solver still works afterwards.
  EXPECT_EQ(solver->Solve(test::InputFor(obs), &r), SolveStatus::OK) << r.message;
  EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6);
}

TEST_P(WmpsSolver, GarbageNeverGivesAnUnexplainedPose) {
  // Random angles: never a crash, and any pose returned explains the data.
  const SolverCase& c = GetParam();
  auto solver = test::MakeSolver(c.name);
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> u(0.0, kTwoPi);
  std::uniform_int_distribution<int> count(0, 6);
  int ok = 0;
  for (int k = 0; k < 300; ++k) {
    std::vector<Observation> obs;
    const int n = count(rng);
    for (int i = 0; i < n; ++i) {
      Observation o;
      o.receiver_id = i + 1;
      o.landmark = RefMap().Find(i + 1)->p;
      o.theta[0] = u(rng);
      o.theta[1] = u(rng);
      obs.push_back(o);
    }
    SolveResult r;
    const SolveStatus s = solver->Solve(test::InputFor(obs), &r);
    if (HasPose(s)) {
      ++ok;
      EXPECT_LE(r.rms_residual_rad, 1e-3);
      EXPECT_TRUE(r.pose.C.allFinite() && r.pose.T.allFinite());
    } else {
      EXPECT_FALSE(r.message.empty()) << ToString(s);
    }
  }
  EXPECT_LT(ok, 30);
}

TEST_P(WmpsSolver, UnknownOptionIsNamed) {
  const SolverCase& c = GetParam();
  SolverOptions o(c.name, "x.yaml:7");
  o.Set("max_residual_rad", "1e-3");
  o.Set("no_such_option", "1");
  std::string e;
  EXPECT_FALSE(test::Plugins().Create(c.name, o, &e));
  EXPECT_NE(e.find("no_such_option"), std::string::npos) << e;
  SolverOptions o2(c.name);
  o2.Set("max_residual_rad", "abc");
  EXPECT_FALSE(test::Plugins().Create(c.name, o2, &e));
  EXPECT_NE(e.find("max_residual_rad"), std::string::npos) << e;
  SolverOptions o3(c.name);
  o3.Set("max_residual_rad", "-1");
  EXPECT_FALSE(test::Plugins().Create(c.name, o3, &e));
  EXPECT_NE(e.find("max_residual_rad"), std::string::npos) << e;
}

INSTANTIATE_TEST_SUITE_P(Solvers, WmpsSolver, ::testing::ValuesIn(kCases), CaseName);

// ---- linear_lsq ----

TEST(LinearLsq, ThreeReceiversAreInsufficient) {
  auto solver = test::MakeSolver("linear_lsq");
  const auto obs = test::ObservationsAt(Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1)));
  std::vector<Observation> three = {obs[0], obs[2], obs[5]};
  SolveResult r;
  EXPECT_EQ(solver->Solve(test::InputFor(three), &r), SolveStatus::INSUFFICIENT_RECEIVERS);
  EXPECT_NE(r.message.find("4"), std::string::npos) << r.message;
}

TEST(LinearLsq, NearlyCoplanarLandmarksAreDegenerate) {
  auto solver = test::MakeSolver("linear_lsq");
  const auto obs = test::ObservationsAt(Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1)));
  // Landmarks 2-5: almost on one line, so almost coplanar too.
  std::vector<Observation> line = {obs[1], obs[2], obs[3], obs[4]};
  SolveResult r;
  EXPECT_EQ(solver->Solve(test::InputFor(line), &r), SolveStatus::DEGENERATE_GEOMETRY);
  EXPECT_NE(r.message.find("coplanar"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("conditioning"), std::string::npos) << r.message;
  // 2-6 is coplanar too (a line and a point), but 1-4 and 6 are not: solved.
  std::vector<Observation> five = {obs[0], obs[1], obs[2], obs[3], obs[5]};
  EXPECT_EQ(solver->Solve(test::InputFor(five), &r), SolveStatus::OK) << r.message;
}

// Four landmarks on one wall (x = 6.6): exactly coplanar.
LandmarkMap WallMap() {
  LandmarkMap m;
  m.Add({1, Vec3(6.6, 1.0, 0.8)});
  m.Add({2, Vec3(6.6, 5.0, 0.9)});
  m.Add({3, Vec3(6.6, 4.5, 2.3)});
  m.Add({4, Vec3(6.6, 1.5, 2.2)});
  return m;
}

TEST(LinearLsq, CoplanarLandmarksAreDegenerateButTheIterativeSolversCope) {
  const LandmarkMap wall = WallMap();
  const Pose truth = Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1.2));
  const auto obs = test::ObservationsAt(truth, RefCal(), wall);
  ASSERT_EQ(obs.size(), 4u);
  SolveResult r;
  auto lin = test::MakeSolver("linear_lsq");
  EXPECT_EQ(lin->Solve(test::InputFor(obs, RefCal(), wall), &r), SolveStatus::DEGENERATE_GEOMETRY);
  EXPECT_NE(r.message.find("conditioning"), std::string::npos) << r.message;
  // The plane-residual solvers need no volume (the distances fix the points).
  for (const char* name : {"penalty_lm", "ipopt_so3"}) {
    auto s = test::MakeSolver(name);
    ASSERT_EQ(s->Solve(test::InputFor(obs, RefCal(), wall), &r), SolveStatus::OK) << name << ": " << r.message;
    EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6) << name;
    EXPECT_LT(RotationDistance(r.pose.C, truth.C), 1e-6) << name;
  }
}

TEST(LinearLsq, ConditioningThresholdIsAnOption) {
  SolverOptions o("linear_lsq");
  o.Set("min_conditioning", "0.5");
  auto strict = test::MakeSolver("linear_lsq", o);
  ASSERT_TRUE(strict);
  const auto obs = test::ObservationsAt(Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1)));
  SolveResult r;
  EXPECT_EQ(strict->Solve(test::InputFor(obs), &r), SolveStatus::DEGENERATE_GEOMETRY);
  SolverOptions bad("linear_lsq");
  bad.Set("min_conditioning", "1.5");
  std::string e;
  EXPECT_FALSE(test::Plugins().Create("linear_lsq", bad, &e));
  EXPECT_NE(e.find("min_conditioning"), std::string::npos) << e;
}

// ---- penalty_lm and ipopt_so3 ----

TEST(PenaltyAndIpopt, ThreeReceiversNeedAPrior) {
  for (const char* name : {"penalty_lm", "ipopt_so3"}) {
    auto solver = test::MakeSolver(name);
    std::mt19937_64 rng(5);
    int ambiguous = 0, exact = 0;
    for (int k = 0; k < 100; ++k) {
      const Pose truth = RandomPose(rng);
      auto obs = test::ObservationsAt(truth);
      if (obs.size() != 6) continue;
      std::vector<Observation> three = {obs[0], obs[2], obs[5]};
      SolveResult r;
      auto in = test::InputFor(three);
      const SolveStatus s = solver->Solve(in, &r);
      if (s == SolveStatus::AMBIGUOUS) {
        ++ambiguous;
      } else {
        ASSERT_EQ(s, SolveStatus::OK) << name << ": " << r.message;
        EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6) << name;
      }
      Pose prior = truth;
      prior.T += Vec3(0.03, -0.03, 0.02);
      prior.C = Eigen::AngleAxisd(2 * kDeg, Vec3(1, 2, 3).normalized()).toRotationMatrix() * prior.C;
      in.prior = &prior;
      ASSERT_EQ(solver->Solve(in, &r), SolveStatus::OK) << name << ": " << r.message;
      EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6) << name;
      EXPECT_LT(RotationDistance(r.pose.C, truth.C), 1e-6) << name;
      ++exact;
    }
    EXPECT_GT(exact, 70) << name;
    EXPECT_GT(ambiguous, 0) << name;
  }
}

TEST(PenaltyAndIpopt, SameOptimumInTheLargePenaltyLimit) {
  // ipopt_so3 is the M -> inf limit of penalty_lm: with the default M = 1e6
  // the two optima agree far below the noise (~0.1 mm).
  auto lm = test::MakeSolver("penalty_lm");
  auto ip = test::MakeSolver("ipopt_so3");
  std::mt19937_64 rng(4242);
  double worst = 0;
  for (int k = 0; k < 100; ++k) {
    const Pose truth = RandomPose(rng);
    const auto obs = Noisy(test::ObservationsAt(truth), 2 * kArcsec, rng);
    SolveResult a, b;
    ASSERT_EQ(lm->Solve(test::InputFor(obs), &a), SolveStatus::OK) << a.message;
    ASSERT_EQ(ip->Solve(test::InputFor(obs), &b), SolveStatus::OK) << b.message;
    worst = std::max(worst, (a.pose.T - b.pose.T).norm());
  }
  std::printf("penalty_lm vs ipopt_so3: worst position difference %.3g m\n", worst);
  EXPECT_LT(worst, 1e-6);
}

TEST(PenaltyLm, SmallPenaltyLeavesTheDistancesSoft) {
  // With M = 1e-2 the distance constraints barely act and the body points
  // follow the noisy planes: clearly worse than the default.
  SolverOptions o("penalty_lm");
  o.Set("distance_penalty", "1e-2");
  auto soft = test::MakeSolver("penalty_lm", o);
  auto hard = test::MakeSolver("penalty_lm");
  ASSERT_TRUE(soft && hard);
  std::mt19937_64 rng(8);
  double se_soft = 0, se_hard = 0;
  int n = 0;
  for (int k = 0; k < 300; ++k) {
    const Pose truth = RandomPose(rng);
    const auto obs = Noisy(test::ObservationsAt(truth), 2 * kArcsec, rng);
    SolveResult a, b;
    if (soft->Solve(test::InputFor(obs), &a) != SolveStatus::OK) continue;
    ASSERT_EQ(hard->Solve(test::InputFor(obs), &b), SolveStatus::OK) << b.message;
    se_soft += (a.pose.T - truth.T).squaredNorm();
    se_hard += (b.pose.T - truth.T).squaredNorm();
    ++n;
  }
  ASSERT_GT(n, 250);
  std::printf("penalty_lm: position RMSE with M = 1e-2: %.4f mm, M = 1e6: %.4f mm\n", 1e3 * std::sqrt(se_soft / n),
              1e3 * std::sqrt(se_hard / n));
  EXPECT_GT(se_soft, 1.2 * se_hard);
}

TEST(PenaltyLm, OptionsAreValidated) {
  std::string e;
  for (const auto& [key, value] : std::vector<std::pair<std::string, std::string>>{
           {"distance_penalty", "0"}, {"orthogonality_penalty", "-1"}, {"max_iterations", "0"},
           {"linear_solver", "sparse_schur"}, {"function_tolerance", "x"}}) {
    SolverOptions o("penalty_lm");
    o.Set(key, value);
    EXPECT_FALSE(test::Plugins().Create("penalty_lm", o, &e)) << key;
    EXPECT_NE(e.find(key), std::string::npos) << e;
  }
  SolverOptions ok("penalty_lm");
  ok.Set("linear_solver", "dense_normal_cholesky");
  ok.Set("distance_penalty", "1e4");
  ok.Set("max_iterations", "20");
  auto s = test::MakeSolver("penalty_lm", ok);
  ASSERT_TRUE(s);
  const Pose truth = Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1));
  SolveResult r;
  ASSERT_EQ(s->Solve(test::InputFor(test::ObservationsAt(truth)), &r), SolveStatus::OK) << r.message;
  EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6);
}

TEST(PenaltyLm, IterationLimitIsNotConverged) {
  SolverOptions o("penalty_lm");
  o.Set("max_iterations", "1");
  auto s = test::MakeSolver("penalty_lm", o);
  ASSERT_TRUE(s);
  std::mt19937_64 rng(3);
  const Pose truth = RandomPose(rng);
  const auto obs = Noisy(test::ObservationsAt(truth), 2 * kArcsec, rng);
  SolveResult r;
  EXPECT_EQ(s->Solve(test::InputFor(obs), &r), SolveStatus::NOT_CONVERGED);
  EXPECT_NE(r.message.find("Ceres"), std::string::npos) << r.message;
}

TEST(IpoptSo3, OptionsAreValidated) {
  std::string e;
  for (const auto& [key, value] : std::vector<std::pair<std::string, std::string>>{
           {"tol", "0"}, {"max_iterations", "-3"}, {"verbose", "maybe"}}) {
    SolverOptions o("ipopt_so3");
    o.Set(key, value);
    EXPECT_FALSE(test::Plugins().Create("ipopt_so3", o, &e)) << key;
    EXPECT_NE(e.find(key), std::string::npos) << e;
  }
}

TEST(IpoptSo3, IterationLimitIsNotConverged) {
  SolverOptions o("ipopt_so3");
  o.Set("max_iterations", "1");
  auto s = test::MakeSolver("ipopt_so3", o);
  ASSERT_TRUE(s);
  std::mt19937_64 rng(3);
  const Pose truth = RandomPose(rng);
  const auto obs = Noisy(test::ObservationsAt(truth), 2 * kArcsec, rng);
  Pose prior = truth;  // far enough to need more than one iteration
  prior.T += Vec3(0.05, 0.05, -0.05);
  auto in = test::InputFor(obs);
  in.prior = &prior;
  SolveResult r;
  EXPECT_EQ(s->Solve(in, &r), SolveStatus::NOT_CONVERGED);
  EXPECT_NE(r.message.find("Ipopt"), std::string::npos) << r.message;
  // And recovers on the next, ordinary solve.
  auto good = test::MakeSolver("ipopt_so3");
  EXPECT_EQ(good->Solve(in, &r), SolveStatus::OK) << r.message;
}

}  // namespace
}  // namespace lps
