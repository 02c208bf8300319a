// closed_form_3pt: noise-free round trips, golden static revolutions, statuses.
#include "test_util.h"

#include <lps/csv.h>
#include <lps/model.h>
#include <lps/timing.h>

#include <random>

namespace lps {
namespace {

using test::RefCal;
using test::RefMap;

TEST(ClosedForm3pt, NoiseFreeRoundTrip1000Poses) {
  auto solver = test::MakeSolver("closed_form_3pt");
  ASSERT_TRUE(solver);
  std::mt19937_64 rng(2024);
  double worst_t = 0, worst_r = 0;
  int n_ok = 0;
  for (int k = 0; k < 1000; ++k) {
    const Pose truth = RandomPose(rng);
    const auto obs = test::ObservationsAt(truth);
    // Near the landmarks some fall outside the fans' reach (elevation above ~52 deg).
    ASSERT_GE(obs.size(), 4u);
    SolveResult r;
    ASSERT_EQ(solver->Solve(test::InputFor(obs), &r), SolveStatus::OK) << k << ": " << r.message;
    worst_t = std::max(worst_t, (r.pose.T - truth.T).norm());
    worst_r = std::max(worst_r, RotationDistance(r.pose.C, truth.C));
    n_ok++;
    EXPECT_LT(r.rms_residual_rad, 1e-9);
    EXPECT_TRUE(r.has_covariance);
  }
  EXPECT_EQ(n_ok, 1000);
  EXPECT_LT(worst_t, 1e-6) << "worst position error " << worst_t;
  EXPECT_LT(worst_r, 1e-6) << "worst rotation error " << worst_r;
}

TEST(ClosedForm3pt, ThreeReceiversWithPriorAndAmbiguity) {
  auto solver = test::MakeSolver("closed_form_3pt");
  std::mt19937_64 rng(5);
  int ambiguous = 0, exact = 0;
  for (int k = 0; k < 200; ++k) {
    const Pose truth = RandomPose(rng);
    auto obs = test::ObservationsAt(truth);
    if (obs.size() != 6) continue;
    // Receivers 1, 3, 6: a well-conditioned triangle.
    std::vector<Observation> three = {obs[0], obs[2], obs[5]};
    SolveResult r;
    auto in = test::InputFor(three);
    const SolveStatus s = solver->Solve(in, &r);
    if (s == SolveStatus::AMBIGUOUS) {
      ++ambiguous;
      EXPECT_GT(r.candidates, 1);
    } else {
      ASSERT_EQ(s, SolveStatus::OK) << r.message;
      EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6);
    }
    // A prior 5 cm / 2 degrees off picks the true root.
    Pose prior = truth;
    prior.T += Vec3(0.03, -0.03, 0.02);
    prior.C = Eigen::AngleAxisd(2 * kDeg, Vec3(1, 2, 3).normalized()).toRotationMatrix() * prior.C;
    in.prior = &prior;
    ASSERT_EQ(solver->Solve(in, &r), SolveStatus::OK) << r.message;
    EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6);
    EXPECT_LT(RotationDistance(r.pose.C, truth.C), 1e-6);
    exact++;
  }
  EXPECT_GT(exact, 150);
  EXPECT_GT(ambiguous, 0) << "three receivers should sometimes admit several poses";
}

TEST(ClosedForm3pt, GoldenStaticRevolutions) {
  test::GoldenRun golden;
  ASSERT_NO_FATAL_FAILURE(test::ReadGoldenRun("static", &golden));
  const auto& revs = golden.revs;
  const auto& truth = golden.truth;
  ASSERT_EQ(revs.size(), 20u);
  EXPECT_EQ(golden.stats.skipped, 0);
  auto solver = test::MakeSolver("closed_form_3pt");
  for (const auto& rev : revs) {
    const std::vector<Observation> obs = test::ObservationsFromHits(rev.hits);
    ASSERT_EQ(obs.size(), rev.hits.size());
    SolveResult r;
    ASSERT_EQ(solver->Solve(test::InputFor(obs), &r), SolveStatus::OK) << r.message;
    const Pose& t = truth.at({rev.transmitter_id, rev.sweep});
    // Timestamps rounded to 1 ns (<= 9.4e-8 rad) limit a six-receiver
    // maximum-likelihood solve to about 1e-6 m; the three-point solve uses one
    // triple and amplifies that rounding 20-80x (measured: 7e-6 to 3.7e-5 m).
    EXPECT_LT((r.pose.T - t.T).norm(), 1e-4) << "sweep " << rev.sweep;
    EXPECT_LT(RotationDistance(r.pose.C, t.C), 3e-5) << "sweep " << rev.sweep;
  }
}

TEST(ClosedForm3pt, Statuses) {
  auto solver = test::MakeSolver("closed_form_3pt");
  const Pose truth = Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1));
  auto obs = test::ObservationsAt(truth);
  SolveResult r;
  // Two receivers.
  std::vector<Observation> two = {obs[0], obs[5]};
  EXPECT_EQ(solver->Solve(test::InputFor(two), &r), SolveStatus::INSUFFICIENT_RECEIVERS);
  EXPECT_FALSE(r.message.empty());
  // Landmarks 2-5 only: collinear to a few millimetres.
  std::vector<Observation> line = {obs[1], obs[2], obs[3], obs[4]};
  EXPECT_EQ(solver->Solve(test::InputFor(line), &r), SolveStatus::DEGENERATE_GEOMETRY);
  EXPECT_NE(r.message.find("collinear"), std::string::npos) << r.message;
  // NaN and out-of-range (negative interval) angles.
  auto bad = obs;
  bad[2].theta[1] = std::nan("");
  EXPECT_EQ(solver->Solve(test::InputFor(bad), &r), SolveStatus::INVALID_INPUT);
  EXPECT_NE(r.message.find("receiver 3"), std::string::npos) << r.message;
  bad = obs;
  bad[0].theta[0] = -0.1;
  EXPECT_EQ(solver->Solve(test::InputFor(bad), &r), SolveStatus::INVALID_INPUT);
  // Duplicate receiver.
  bad = obs;
  bad[1].receiver_id = bad[0].receiver_id;
  EXPECT_EQ(solver->Solve(test::InputFor(bad), &r), SolveStatus::INVALID_INPUT);
  // Zero observations.
  std::vector<Observation> none;
  EXPECT_EQ(solver->Solve(test::InputFor(none), &r), SolveStatus::INSUFFICIENT_RECEIVERS);
}

TEST(ClosedForm3pt, UnknownOptionIsNamed) {
  SolverOptions o("closed_form_3pt", "x.yaml:3");
  o.Set("colinear_sine", "0.1");
  std::string e;
  EXPECT_FALSE(test::Plugins().Create("closed_form_3pt", o, &e));
  EXPECT_NE(e.find("colinear_sine"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown option"), std::string::npos) << e;
  SolverOptions o2("closed_form_3pt");
  o2.Set("collinear_sine", "abc");
  EXPECT_FALSE(test::Plugins().Create("closed_form_3pt", o2, &e));
  EXPECT_NE(e.find("collinear_sine"), std::string::npos) << e;
}

}  // namespace
}  // namespace lps
