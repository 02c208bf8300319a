// ml_refine: noise-free recovery, golden vectors, the Cramér–Rao bound, motion
// within a revolution, statuses and options.
#include "test_util.h"

#include <lps/csv.h>
#include <lps/model.h>
#include <lps/pipeline.h>
#include <lps/timing.h>

#include <Eigen/Cholesky>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <random>

// Counts every operator new of the process (the dlopen'ed plugins resolve to
// this definition too), for MlRefineBackends.NativeSolveDoesNotAllocate.
namespace {
std::atomic<long> g_news{0};
}  // namespace
// Not inlined: GCC would otherwise pair the inlined free() with the
// operator new at each call site (-Wmismatched-new-delete).
__attribute__((noinline)) void* operator new(std::size_t n) {
  g_news.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
__attribute__((noinline)) void operator delete(void* p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace lps {
namespace {

using test::RefCal;
using test::RefMap;

SolverOptions MlOptions(const std::string& backend, const std::string& motion, const std::string& deriv = "auto") {
  SolverOptions o("ml_refine");
  o.Set("backend", backend);
  o.Set("motion", motion);
  o.Set("derivatives", deriv);
  return o;
}

// The default options, but for the backend.
SolverOptions MlDefaults(const std::string& backend) {
  SolverOptions o("ml_refine");
  o.Set("backend", backend);
  return o;
}

// Every behavioural test runs on both backends (native: the plugin's own
// Levenberg-Marquardt; ceres: ceres::Solve).
class MlRefine : public ::testing::TestWithParam<std::string> {
 protected:
  const std::string& backend() const { return GetParam(); }
  SolverOptions Ml(const std::string& motion, const std::string& deriv = "auto") const {
    return MlOptions(backend(), motion, deriv);
  }
};

// The frozen-pose three-point solve sees residuals of ~1e-3 rad on a moving
// transmitter (6.7 mm per revolution at 5 m); its default acceptance gate
// (1e-3 rad) would reject the seed, so the chain opens it.
SolverOptions ClosedFormForMotion() {
  SolverOptions o("closed_form_3pt");
  o.Set("max_residual_rad", "0.2");
  return o;
}

Pose Perturb(const Pose& p, std::mt19937_64& rng, double dt_m, double dr_rad) {
  std::normal_distribution<double> g(0, 1);
  Pose q = p;
  const Vec3 dt(g(rng), g(rng), g(rng));
  const Vec3 ax(g(rng), g(rng), g(rng));
  q.T += dt.normalized() * dt_m;
  q.C = Eigen::AngleAxisd(dr_rad, ax.normalized()).toRotationMatrix() * q.C;
  return q;
}

double PositionBound(const Mat6& cov) { return cov.topLeftCorner<3, 3>().trace(); }

// Position block of the Cramér–Rao bound of the joint model (pose + yaw rate
// about the vertical N axis, the rest of the twist known), by central
// differences of the hit angles at each hit's own instant (independent of the
// plugin's analytic Jacobians). Returns the trace (m^2).
double JointPositionBound(const TransmitterCalibration& cal, const Pose& pose, const Twist& tw,
                          const std::vector<Observation>& obs, double omega, bool with_rate = true) {
  const int dim = with_rate ? 7 : 6;
  Eigen::Matrix<double, 7, 7> info = Eigen::Matrix<double, 7, 7>::Zero();
  auto angle = [&](const Eigen::Matrix<double, 7, 1>& d, const Observation& o, int m) {
    Pose p = pose;
    p.T += d.head<3>();
    const Vec3 r = d.segment<3>(3);
    if (r.norm() > 0) p.C = Eigen::AngleAxisd(r.norm(), r.normalized()).toRotationMatrix() * p.C;
    Twist t = tw;
    t.w.z() += d(6);
    const Pose pm = Propagate(p, t, o.theta[m] / omega);
    const Vec3 pb = pm.ToBody(o.landmark);
    double th;
    HitAngleT(cal.planes[m], pb.x(), pb.y(), pb.z(), &th);
    return th;
  };
  for (const auto& o : obs) {
    for (int m = 0; m < 2; ++m) {
      Eigen::Matrix<double, 1, 7> j;
      for (int k = 0; k < 7; ++k) {
        Eigen::Matrix<double, 7, 1> d = Eigen::Matrix<double, 7, 1>::Zero();
        const double h = k == 6 ? 1e-4 : 1e-6;
        d(k) = h;
        const double up = angle(d, o, m);
        d(k) = -h;
        j(k) = WrapPi(up - angle(d, o, m)) / (2 * h);
      }
      info.noalias() += j.transpose() * j;
    }
  }
  Eigen::MatrixXd inf = info.topLeftCorner(dim, dim);
  const Eigen::MatrixXd cov = inf.ldlt().solve(Eigen::MatrixXd::Identity(dim, dim)) * (cal.sigma * cal.sigma);
  return cov.topLeftCorner<3, 3>().trace();
}

TEST_P(MlRefine, NoiseFreeAfterClosedForm1000Poses) {
  auto cf = test::MakeSolver("closed_form_3pt");
  for (const char* deriv : {"auto", "analytic"}) {
    auto solver = test::MakeSolver("ml_refine", Ml("history", deriv));
    ASSERT_TRUE(solver);
    std::mt19937_64 rng(11);
    double worst_t = 0, worst_r = 0;
    for (int k = 0; k < 1000; ++k) {
      const Pose truth = RandomPose(rng);
      const auto obs = test::ObservationsAt(truth);
      ASSERT_GE(obs.size(), 4u);
      auto in = test::InputFor(obs);
      SolveResult r0, r;
      ASSERT_EQ(cf->Solve(in, &r0), SolveStatus::OK) << r0.message;
      // The closed-form pose (exact up to rounding) seeds; the 2 cm / 1 degree
      // starts are in NoiseFreeFromPerturbedTruthNeverWrong.
      in.prior = &r0.pose;
      ASSERT_EQ(solver->Solve(in, &r), SolveStatus::OK) << deriv << " " << k << ": " << r.message;
      worst_t = std::max(worst_t, (r.pose.T - truth.T).norm());
      worst_r = std::max(worst_r, RotationDistance(r.pose.C, truth.C));
      EXPECT_LT(r.rms_residual_rad, 1e-9);
      EXPECT_TRUE(r.has_covariance);
      EXPECT_EQ(r.receivers_used, static_cast<int>(obs.size()));
    }
    EXPECT_LT(worst_t, 1e-6) << deriv << ": worst position error " << worst_t;
    EXPECT_LT(worst_r, 1e-6) << deriv << ": worst rotation error " << worst_r;
  }
}

TEST_P(MlRefine, NoiseFreeFromPerturbedTruthNeverWrong) {
  // From truth + 2 cm / 1 degree: a start that puts a receiver at the edge of
  // a fan's reach out of it may fail, but only with NOT_CONVERGED, never as a
  // wrong pose.
  auto solver = test::MakeSolver("ml_refine", Ml("none"));
  std::mt19937_64 rng(12);
  int ok = 0, failed = 0;
  for (int k = 0; k < 1000; ++k) {
    const Pose truth = RandomPose(rng);
    const auto obs = test::ObservationsAt(truth);
    const Pose start = Perturb(truth, rng, 0.02, 1 * kDeg);
    auto in = test::InputFor(obs);
    in.prior = &start;
    SolveResult r;
    const SolveStatus s = solver->Solve(in, &r);
    if (s == SolveStatus::OK) {
      ++ok;
      EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6) << k;
      EXPECT_LT(RotationDistance(r.pose.C, truth.C), 1e-6) << k;
    } else {
      ++failed;
      EXPECT_EQ(s, SolveStatus::NOT_CONVERGED) << k << ": " << r.message;
    }
  }
  std::printf("perturbed truth: %d OK, %d NOT_CONVERGED\n", ok, failed);
  EXPECT_GE(ok, 990);
}

TEST_P(MlRefine, AnalyticAndAutomaticDerivativesAgree) {
  // Same optimum on noisy, moving data with the yaw rate estimated jointly.
  auto a = test::MakeSolver("ml_refine", Ml("joint", "auto"));
  auto b = test::MakeSolver("ml_refine", Ml("joint", "analytic"));
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0, 1);
  for (int k = 0; k < 100; ++k) {
    const Pose truth = RandomPose(rng);
    Twist tw;
    tw.v = Vec3(0.2 * g(rng), 0.2 * g(rng), 0.02 * g(rng));
    tw.w = Vec3(0.01 * g(rng), 0.01 * g(rng), 0.3 * g(rng));
    auto obs = test::ObservationsAt(truth);
    for (auto& o : obs)
      for (double& th : o.theta) th = WrapTwoPi(th + 5 * kArcsec * g(rng));
    const Pose start = Perturb(truth, rng, 0.01, 0.5 * kDeg);
    auto in = test::InputFor(obs);
    in.prior = &start;
    in.twist = &tw;
    SolveResult ra, rb;
    ASSERT_EQ(a->Solve(in, &ra), SolveStatus::OK) << ra.message;
    ASSERT_EQ(b->Solve(in, &rb), SolveStatus::OK) << rb.message;
    EXPECT_LT((ra.pose.T - rb.pose.T).norm(), 1e-7);
    EXPECT_LT(RotationDistance(ra.pose.C, rb.pose.C), 1e-7);
    ASSERT_TRUE(ra.has_twist && rb.has_twist);
    EXPECT_NEAR(ra.twist.w.z(), rb.twist.w.z(), 1e-5);
  }
}

TEST_P(MlRefine, GoldenStaticRevolutionsAfterClosedForm) {
  test::GoldenRun golden;
  ASSERT_NO_FATAL_FAILURE(test::ReadGoldenRun("static", &golden));
  const auto& revs = golden.revs;
  const auto& truth = golden.truth;
  ASSERT_EQ(revs.size(), 20u);
  auto cf = test::MakeSolver("closed_form_3pt");
  auto ml = test::MakeSolver("ml_refine", Ml("none"));
  double worst_cf = 0, worst_ml = 0, worst_r = 0;
  for (const auto& rev : revs) {
    const auto obs = test::ObservationsFromHits(rev.hits, RefCal().omega);
    auto in = test::InputFor(obs);
    SolveResult r0, r1;
    ASSERT_EQ(cf->Solve(in, &r0), SolveStatus::OK) << r0.message;
    in.prior = &r0.pose;
    ASSERT_EQ(ml->Solve(in, &r1), SolveStatus::OK) << r1.message;
    const Pose& t = truth.at({rev.transmitter_id, rev.sweep});
    worst_cf = std::max(worst_cf, (r0.pose.T - t.T).norm());
    worst_ml = std::max(worst_ml, (r1.pose.T - t.T).norm());
    worst_r = std::max(worst_r, RotationDistance(r1.pose.C, t.C));
    // The 1-ns rounding is at most 9.4e-8 rad = 0.019 arc-seconds per angle
    // (uniform: 5.4e-8 rad RMS); the residual must stay at that level.
    EXPECT_LT(r1.rms_residual_rad, 9.4e-8);
  }
  std::printf("golden static: worst position closed_form_3pt %.3g m, ml_refine %.3g m; rotation %.3g rad\n",
              worst_cf, worst_ml, worst_r);
  // Rounding noise of 5.4e-8 rad RMS is 0.0135 x the 2-arc-second sigma, so
  // the CRB scales to ~0.0135 x (0.1-0.6 mm) ~ 1.5e-6 - 8e-6 m at 1 sigma:
  // the ML solve must reach that level (measured worst 3e-6 m) and beat the
  // three-point solve, which uses one triple.
  EXPECT_LT(worst_ml, 1e-5);
  EXPECT_LT(worst_r, 5e-6);
  EXPECT_LT(worst_ml, worst_cf);
}

TEST_P(MlRefine, StaticStatisticsReachCramerRaoBound) {
  // sigma = 2", 2000 random poses, chain closed_form_3pt -> ml_refine.
  auto cf = test::MakeSolver("closed_form_3pt");
  auto ml = test::MakeSolver("ml_refine", Ml("none"));
  const TransmitterCalibration& cal = RefCal();
  ASSERT_NEAR(cal.sigma, 2 * kArcsec, 1e-15);
  std::mt19937_64 rng(2026);
  std::normal_distribution<double> g(0, 1);
  double se_pos = 0, crb_pos = 0, se_rot = 0, crb_rot = 0;
  int n = 0;
  const int kTrials = 2000;
  for (int k = 0; k < kTrials; ++k) {
    const Pose truth = RandomPose(rng);
    auto obs = test::ObservationsAt(truth);
    for (auto& o : obs)
      for (double& th : o.theta) th = WrapTwoPi(th + cal.sigma * g(rng));
    auto in = test::InputFor(obs);
    SolveResult r0, r1;
    ASSERT_EQ(cf->Solve(in, &r0), SolveStatus::OK) << k << ": " << r0.message;
    in.prior = &r0.pose;
    ASSERT_EQ(ml->Solve(in, &r1), SolveStatus::OK) << k << ": " << r1.message;
    std::vector<Vec3> pts;
    for (const auto& o : obs) pts.push_back(o.landmark);
    Mat6 crb;
    ASSERT_TRUE(PoseCovariance(cal, truth, pts.data(), static_cast<int>(pts.size()), cal.sigma, &crb));
    se_pos += (r1.pose.T - truth.T).squaredNorm();
    crb_pos += PositionBound(crb);
    const Eigen::AngleAxisd e(r1.pose.C * truth.C.transpose());
    se_rot += e.angle() * e.angle();
    crb_rot += crb.bottomRightCorner<3, 3>().trace();
    ++n;
  }
  const double ratio = std::sqrt(se_pos / crb_pos);
  const double ratio_rot = std::sqrt(se_rot / crb_rot);
  std::printf("static sigma=2\": position RMSE %.4f mm, CRB %.4f mm, ratio %.4f; rotation ratio %.4f\n",
              1e3 * std::sqrt(se_pos / n), 1e3 * std::sqrt(crb_pos / n), ratio, ratio_rot);
  EXPECT_EQ(n, kTrials);
  EXPECT_LT(std::fabs(ratio - 1.0), 0.05);
  EXPECT_LT(std::fabs(ratio_rot - 1.0), 0.05);
}

TEST_P(MlRefine, DefaultOptionsOnIndependentStaticRevolutionsStayAtBound) {
  // Default motion (history) with no twist given: a static revolution fits,
  // so the start-up bootstrap (velocity + yaw rate) must not kick in.
  auto cf = test::MakeSolver("closed_form_3pt");
  auto ml = test::MakeSolver("ml_refine", MlDefaults(backend()));
  const TransmitterCalibration& cal = RefCal();
  std::mt19937_64 rng(99);
  std::normal_distribution<double> g(0, 1);
  double se = 0, crb = 0;
  for (int k = 0; k < 500; ++k) {
    const Pose truth = RandomPose(rng);
    auto obs = test::ObservationsAt(truth);
    for (auto& o : obs)
      for (double& th : o.theta) th = WrapTwoPi(th + cal.sigma * g(rng));
    auto in = test::InputFor(obs);
    SolveResult r0, r1;
    ASSERT_EQ(cf->Solve(in, &r0), SolveStatus::OK) << r0.message;
    in.prior = &r0.pose;
    ASSERT_EQ(ml->Solve(in, &r1), SolveStatus::OK) << r1.message;
    EXPECT_FALSE(r1.has_twist) << k;
    std::vector<Vec3> pts;
    for (const auto& o : obs) pts.push_back(o.landmark);
    Mat6 c;
    ASSERT_TRUE(PoseCovariance(cal, truth, pts.data(), static_cast<int>(pts.size()), cal.sigma, &c));
    se += (r1.pose.T - truth.T).squaredNorm();
    crb += PositionBound(c);
  }
  EXPECT_LT(std::sqrt(se / crb), 1.1);
}

struct MovingRun {
  double rmse = 0, bound_joint = 0, bound_static = 0, worst = 0;
  int used = 0, failures = 0;
};

// Pipeline closed_form_3pt -> ml_refine with tracking over a simulated
// trajectory; statistics after `warmup` revolutions.
MovingRun RunMoving(const std::string& backend, const std::string& motion, const CircleWeave& path, int revs, int warmup,
                    uint64_t seed) {
  Config cfg = test::ReferenceConfig();
  TransmitterConfig& tx = cfg.transmitters.at(0);
  tx.chain = {"closed_form_3pt", "ml_refine"};
  cfg.tracking.estimator = TrackingOptions::Estimator::kChain;  // the chain's own tracking
  tx.solver_options["ml_refine"] = MlOptions(backend, motion);
  tx.solver_options["closed_form_3pt"] = ClosedFormForMotion();
  std::string err;
  auto pipe = Pipeline::Create(test::Plugins(), tx, cfg, &err);
  EXPECT_TRUE(pipe) << err;
  MovingRun out;
  if (!pipe) return out;
  SimOptions so;
  so.sigma = tx.calib.sigma;
  so.seed = seed;
  Simulator sim(tx.calib, cfg.landmarks, so);
  const auto run = sim.Run([&](double t) { return path(t); }, revs);
  double se = 0, bj = 0, bs = 0;
  const double period = tx.calib.PeriodSeconds();
  for (size_t k = 0; k < run.size(); ++k) {
    const auto obs = test::ObservationsFromHits(run[k].hits, tx.calib.omega);
    SolveResult r;
    std::string stages;
    const double t = k * period;
    const SolveStatus s = pipe->Solve(obs.data(), static_cast<int>(obs.size()), tx.calib.omega, t, &r, &stages);
    if (static_cast<int>(k) < warmup) continue;
    if (!HasPose(s)) {
      if (out.failures < 3) std::printf("  revolution %zu: %s: %s\n", k, stages.c_str(), r.message.c_str());
      ++out.failures;
      continue;
    }
    EXPECT_EQ(stages, "closed_form_3pt>ml_refine");
    const Pose& truth = run[k].truth;
    // True twist at the strobe by central differences of the path.
    const double h = 1e-4;
    const Pose a = path(t - h), b = path(t + h);
    Twist tw;
    tw.v = (b.T - a.T) / (2 * h);
    const Eigen::AngleAxisd aa(b.C * a.C.transpose());
    tw.w = aa.axis() * aa.angle() / (2 * h);
    const double e2 = (r.pose.T - truth.T).squaredNorm();
    se += e2;
    out.worst = std::max(out.worst, std::sqrt(e2));
    bj += JointPositionBound(tx.calib, truth, tw, obs, tx.calib.omega, true);
    bs += JointPositionBound(tx.calib, truth, tw, obs, tx.calib.omega, false);
    ++out.used;
  }
  if (out.used) {
    out.rmse = std::sqrt(se / out.used);
    out.bound_joint = std::sqrt(bj / out.used);
    out.bound_static = std::sqrt(bs / out.used);
  }
  return out;
}

TEST_P(MlRefine, MovingTransmitterReachesJointBound) {
  // 0.2 m/s on a 1.5 m circle with a +-12 deg weave of period 6 s: yaw rate
  // 0.133 + 0.22 = up to 0.35 rad/s (20 deg/s), sigma = 2".
  CircleWeave path;
  path.weave = 12 * kDeg;
  const MovingRun joint = RunMoving(backend(), "joint", path, 310, 10, 77);
  const MovingRun frozen = RunMoving(backend(), "none", path, 310, 10, 77);
  std::printf(
      "moving 0.2 m/s: joint RMSE %.4f mm (joint CRB %.4f mm, ratio %.3f; static-model CRB %.4f mm), worst %.3f mm; "
      "frozen RMSE %.3f mm (x%.1f static CRB), worst %.3f mm\n",
      1e3 * joint.rmse, 1e3 * joint.bound_joint, joint.rmse / joint.bound_joint, 1e3 * joint.bound_static,
      1e3 * joint.worst, 1e3 * frozen.rmse, frozen.rmse / frozen.bound_static, 1e3 * frozen.worst);
  EXPECT_EQ(joint.used, 300);
  EXPECT_EQ(joint.failures, 0);
  EXPECT_LT(joint.rmse, 1.5 * joint.bound_joint);
  EXPECT_LT(joint.worst, 0.01);
  // The frozen-pose solve on the same data is far off (20-70 x).
  EXPECT_GT(frozen.rmse, 5 * joint.rmse);
}

TEST_P(MlRefine, GoldenMovingVectors) {
  test::GoldenRun golden;
  ASSERT_NO_FATAL_FAILURE(test::ReadGoldenRun("moving", &golden));
  const auto& revs = golden.revs;
  const auto& truth = golden.truth;
  ASSERT_EQ(revs.size(), 60u);
  std::string err;
  std::map<std::string, double> worst, rms;
  for (const std::string motion : {"none", "history", "joint"}) {
    Config cfg = test::ReferenceConfig();
    TransmitterConfig& tx = cfg.transmitters.at(0);
    tx.chain = {"closed_form_3pt", "ml_refine"};
    cfg.tracking.estimator = TrackingOptions::Estimator::kChain;
    tx.solver_options["ml_refine"] = Ml(motion);
    tx.solver_options["closed_form_3pt"] = ClosedFormForMotion();
    auto pipe = Pipeline::Create(test::Plugins(), tx, cfg, &err);
    ASSERT_TRUE(pipe) << err;
    double ss = 0;
    int n = 0;
    for (const auto& rev : revs) {
      const auto obs = test::ObservationsFromHits(rev.hits, tx.calib.omega);
      SolveResult r;
      const double t = 1e-9 * static_cast<double>(rev.hits.at(0).t0 - 1700000000000000000LL);
      const SolveStatus s = pipe->Solve(obs.data(), static_cast<int>(obs.size()), tx.calib.omega, t, &r, nullptr);
      ASSERT_TRUE(HasPose(s)) << motion << " sweep " << rev.sweep << ": " << r.message;
      if (rev.sweep < 10) continue;
      const double e = (r.pose.T - truth.at({rev.transmitter_id, rev.sweep}).T).norm();
      worst[motion] = std::max(worst[motion], e);
      ss += e * e;
      ++n;
    }
    rms[motion] = std::sqrt(ss / n);
  }
  {
    // The true twist at each strobe (central differences of the truth over
    // +-1 revolution), as a gyro and odometry would give it.
    for (const std::string motion : {"history", "joint"}) {
    auto ml = test::MakeSolver("ml_refine", Ml(motion));
    double ss = 0;
    int n = 0;
    const std::string key = "true_twist_" + motion;
    for (size_t k = 1; k + 1 < revs.size(); ++k) {
      const Pose& a = truth.at({1, revs[k - 1].sweep});
      const Pose& b = truth.at({1, revs[k + 1].sweep});
      const Pose& t = truth.at({1, revs[k].sweep});
      const double dt = 2 * RefCal().PeriodSeconds();
      Twist tw;
      tw.v = (b.T - a.T) / dt;
      const Eigen::AngleAxisd aa(b.C * a.C.transpose());
      tw.w = aa.axis() * aa.angle() / dt;
      const auto obs = test::ObservationsFromHits(revs[k].hits, RefCal().omega);
      auto in = test::InputFor(obs);
      in.prior = &t;
      in.twist = &tw;
      SolveResult r;
      ASSERT_EQ(ml->Solve(in, &r), SolveStatus::OK) << r.message;
      const double e = (r.pose.T - t.T).norm();
      worst[key] = std::max(worst[key], e);
      ss += e * e;
      ++n;
    }
    rms[key] = std::sqrt(ss / n);
    std::printf("golden moving, true twist given (%s): RMS %.4g m, worst %.4g m\n", motion.c_str(), rms[key], worst[key]);
    }
  }
  std::printf("golden moving (exact data) position RMS / worst: none %.4g / %.4g m, history %.4g / %.4g m, joint %.4g / "
              "%.4g m\n",
              rms["none"], worst["none"], rms["history"], worst["history"], rms["joint"], worst["joint"]);
  // Frozen pose: biased by the 6.7 mm travelled per revolution.
  EXPECT_GT(worst["none"], 1e-3);
  // The motion models remove the bias; what is left is the constant-twist
  // model's error on a curved, weaving path.
  EXPECT_LT(worst["joint"], 0.1 * worst["none"]);
  EXPECT_LT(worst["history"], 0.2 * worst["none"]);
}

TEST_P(MlRefine, Statuses) {
  auto solver = test::MakeSolver("ml_refine", MlDefaults(backend()));
  const Pose truth = Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1));
  auto obs = test::ObservationsAt(truth);
  ASSERT_EQ(obs.size(), 6u);
  SolveResult r;
  // No prior: ml_refine must follow another stage.
  auto in = test::InputFor(obs);
  EXPECT_EQ(solver->Solve(in, &r), SolveStatus::INVALID_INPUT);
  EXPECT_NE(r.message.find("must follow another stage"), std::string::npos) << r.message;
  in.prior = &truth;
  EXPECT_EQ(solver->Solve(in, &r), SolveStatus::OK) << r.message;
  // Two receivers.
  std::vector<Observation> two = {obs[0], obs[5]};
  auto in2 = test::InputFor(two);
  in2.prior = &truth;
  EXPECT_EQ(solver->Solve(in2, &r), SolveStatus::INSUFFICIENT_RECEIVERS);
  EXPECT_FALSE(r.message.empty());
  // NaN angle.
  auto bad = obs;
  bad[2].theta[0] = std::nan("");
  auto in3 = test::InputFor(bad);
  in3.prior = &truth;
  EXPECT_EQ(solver->Solve(in3, &r), SolveStatus::INVALID_INPUT);
  EXPECT_NE(r.message.find("receiver 3"), std::string::npos) << r.message;
  // NaN prior.
  Pose nan_prior = truth;
  nan_prior.T.x() = std::nan("");
  in.prior = &nan_prior;
  EXPECT_EQ(solver->Solve(in, &r), SolveStatus::INVALID_INPUT);
  // A start from which a receiver is out of the fans' reach cannot be evaluated.
  Pose far = truth;
  far.C = Eigen::AngleAxisd(kPi / 2, Vec3::UnitX()).toRotationMatrix();
  in.prior = &far;
  const SolveStatus s = solver->Solve(in, &r);
  if (s == SolveStatus::OK) {
    // Either Ceres found its way back to the true pose, or it stopped in a
    // local minimum whose residual is far above sigma (the pipeline flags that
    // pose HIGH_RESIDUAL).
    if ((r.pose.T - truth.T).norm() > 1e-6) {
      EXPECT_GT(r.rms_residual_rad, 100 * RefCal().sigma);
    }
  } else {
    EXPECT_EQ(s, SolveStatus::NOT_CONVERGED);
    EXPECT_FALSE(r.message.empty());
  }
}

TEST_P(MlRefine, RobustLossRejectsABadReceiver) {
  SolverOptions o = MlDefaults(backend());
  o.Set("motion", "none");
  o.Set("loss", "cauchy");
  o.Set("loss_scale", "3");
  auto robust = test::MakeSolver("ml_refine", o);
  auto plain = test::MakeSolver("ml_refine", Ml("none"));
  std::mt19937_64 rng(9);
  int better = 0, trials = 0;
  for (int k = 0; k < 50; ++k) {
    const Pose truth = RandomPose(rng);
    auto obs = test::ObservationsAt(truth);
    if (obs.size() < 6) continue;
    obs[3].theta[0] = WrapTwoPi(obs[3].theta[0] + 200 * kArcsec);  // one bad timing
    auto in = test::InputFor(obs);
    in.prior = &truth;
    SolveResult a, b;
    ASSERT_EQ(robust->Solve(in, &a), SolveStatus::OK) << a.message;
    ASSERT_EQ(plain->Solve(in, &b), SolveStatus::OK) << b.message;
    ++trials;
    if ((a.pose.T - truth.T).norm() < 0.5 * (b.pose.T - truth.T).norm()) ++better;
  }
  ASSERT_GT(trials, 20);
  EXPECT_GT(better, trials * 8 / 10);
}

TEST(MlRefineOptions, AreChecked) {
  std::string e;
  SolverOptions o("ml_refine", "x.yaml:7");
  o.Set("motoin", "joint");
  EXPECT_FALSE(test::Plugins().Create("ml_refine", o, &e));
  EXPECT_NE(e.find("motoin"), std::string::npos) << e;
  SolverOptions o2("ml_refine");
  o2.Set("motion", "sometimes");
  EXPECT_FALSE(test::Plugins().Create("ml_refine", o2, &e));
  EXPECT_NE(e.find("motion"), std::string::npos) << e;
  SolverOptions o3("ml_refine");
  o3.Set("loss_scale", "-1");
  EXPECT_FALSE(test::Plugins().Create("ml_refine", o3, &e));
  EXPECT_NE(e.find("loss_scale"), std::string::npos) << e;
  SolverOptions o4("ml_refine");
  o4.Set("backend", "cuda");
  EXPECT_FALSE(test::Plugins().Create("ml_refine", o4, &e));
  EXPECT_NE(e.find("backend"), std::string::npos) << e;
  EXPECT_NE(e.find("cuda"), std::string::npos) << e;
  for (const char* b : {"native", "ceres"}) {
    for (const char* d : {"auto", "analytic"}) {
      EXPECT_TRUE(test::Plugins().Create("ml_refine", MlOptions(b, "joint", d), &e)) << b << " " << d << ": " << e;
    }
  }
}

TEST_P(MlRefine, IterationLimitIsNotConverged) {
  SolverOptions o = Ml("none", "analytic");
  o.Set("max_iterations", "1");
  auto solver = test::MakeSolver("ml_refine", o);
  std::mt19937_64 rng(5);
  const Pose truth = RandomPose(rng);
  const auto obs = test::ObservationsAt(truth);
  const Pose start = Perturb(truth, rng, 0.02, 1 * kDeg);
  auto in = test::InputFor(obs);
  in.prior = &start;
  SolveResult r;
  EXPECT_EQ(solver->Solve(in, &r), SolveStatus::NOT_CONVERGED);
  EXPECT_NE(r.message.find("iteration limit"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find(backend() == "native" ? "native LM" : "Ceres"), std::string::npos) << r.message;
  // Iteration 0 and the one allowed step, as Ceres counts them.
  EXPECT_EQ(r.iterations, 2) << r.message;
}

INSTANTIATE_TEST_SUITE_P(Backends, MlRefine, ::testing::Values("native", "ceres"),
                         [](const ::testing::TestParamInfo<std::string>& i) { return i.param; });

// Exact hit angles of a transmitter moving with the constant twist `tw` from
// `truth` at the strobe (each hit at its own instant theta / omega, the
// plugin's motion model): theta = HitAngle(pose at theta / omega) solved by
// fixed-point iteration (the motion within a revolution moves theta by ~1e-3).
std::vector<Observation> ObservationsMoving(const Pose& truth, const Twist& tw, double omega) {
  std::vector<Observation> obs = test::ObservationsAt(truth);
  std::vector<Observation> out;
  for (Observation o : obs) {
    bool ok = true;
    for (int m = 0; m < 2 && ok; ++m) {
      for (int it = 0; it < 50; ++it) {
        const Vec3 pb = Propagate(truth, tw, o.theta[m] / omega).ToBody(o.landmark);
        const auto th = HitAngle(RefCal().planes[m], pb);
        if (!th) {
          ok = false;
          break;
        }
        o.theta[m] = *th;
      }
    }
    if (ok) out.push_back(o);
  }
  return out;
}

struct BackendPair {
  std::unique_ptr<Solver> native, ceres;
  explicit BackendPair(const std::string& motion, const std::string& deriv = "analytic",
                       const std::string& loss = "none", const std::string& max_iterations = "50") {
    SolverOptions a = MlOptions("native", motion, deriv), b = MlOptions("ceres", motion, deriv);
    for (SolverOptions* o : {&a, &b}) {
      o->Set("loss", loss);
      o->Set("max_iterations", max_iterations);
    }
    native = test::MakeSolver("ml_refine", a);
    ceres = test::MakeSolver("ml_refine", b);
  }
};

TEST(MlRefineBackends, AgreeOnNoiseFreeRoundTrips) {
  // Noise-free data, each motion model with its own exact data (frozen pose,
  // the given twist, the yaw rate to be found, the start-up bootstrap of v
  // and w_z): both backends must return the truth, and each other, to 1e-9.
  struct Case {
    const char* motion;
    const char* deriv;
    bool moving, give_twist;
  };
  const Case cases[] = {{"none", "analytic", false, false},  {"none", "auto", false, false},
                        {"history", "analytic", true, true}, {"joint", "analytic", true, true},
                        {"joint", "auto", true, true},       {"history", "analytic", true, false}};
  for (const Case& c : cases) {
    const bool bootstrap = c.moving && !c.give_twist;
    const std::string label = std::string(c.motion) + "/" + c.deriv + (bootstrap ? " (bootstrap)" : "");
    BackendPair bp(c.motion, c.deriv);
    std::mt19937_64 rng(21);
    std::normal_distribution<double> g(0, 1);
    double worst_t = 0, worst_r = 0, worst_truth = 0, worst_wz = 0, worst_v = 0;
    int solved = 0, failed = 0, bootstrapped = 0, local_minima = 0;
    for (int k = 0; k < 300; ++k) {
      const Pose truth = RandomPose(rng);
      Twist tw;
      if (c.moving) {
        tw.v = Vec3(0.2 * g(rng), 0.2 * g(rng), 0.02 * g(rng));
        // The bootstrap estimates v and w_z only (w_x, w_y as given: zero).
        tw.w = Vec3(bootstrap ? 0.0 : 0.01 * g(rng), bootstrap ? 0.0 : 0.01 * g(rng), 0.3 * g(rng));
      }
      const auto obs = c.moving ? ObservationsMoving(truth, tw, RefCal().omega) : test::ObservationsAt(truth);
      if (obs.size() < (bootstrap ? 6u : 5u)) continue;  // bootstrap_min_receivers, joint_min_receivers
      // joint starts from the history twist with a wrong yaw rate.
      Twist given = tw;
      if (std::string(c.motion) == "joint") given.w.z() += 0.05;
      const Pose start = Perturb(truth, rng, 0.01, 0.5 * kDeg);
      auto in = test::InputFor(obs);
      in.prior = &start;
      in.twist = c.give_twist ? &given : nullptr;
      SolveResult a, b;
      // A start that puts a receiver beyond a fan's reach may fail (see
      // NoiseFreeFromPerturbedTruthNeverWrong): then on both backends alike.
      const SolveStatus sa = bp.native->Solve(in, &a), sb = bp.ceres->Solve(in, &b);
      ASSERT_EQ(sa, sb) << label << " " << k << ": " << a.message << " | " << b.message;
      if (sa != SolveStatus::OK) {
        EXPECT_EQ(sa, SolveStatus::NOT_CONVERGED) << a.message;
        ++failed;
        continue;
      }
      ASSERT_EQ(a.has_twist, b.has_twist);
      if (bootstrap && a.rms_residual_rad > 1e-9) {
        // 10 unknowns from 12 angles: a few starts end in another local
        // minimum (residual RMS 7 - 160 sigma, flagged HIGH_RESIDUAL by the
        // pipeline); the same one on both backends.
        ++local_minima;
        EXPECT_GT(b.rms_residual_rad, 1e-9) << k;
        EXPECT_LT((a.pose.T - b.pose.T).norm(), 1e-6) << k;
        continue;
      }
      ++solved;
      worst_t = std::max(worst_t, (a.pose.T - b.pose.T).norm());
      worst_r = std::max(worst_r, RotationDistance(a.pose.C, b.pose.C));
      worst_truth = std::max({worst_truth, (a.pose.T - truth.T).norm(), (b.pose.T - truth.T).norm(),
                              RotationDistance(a.pose.C, truth.C), RotationDistance(b.pose.C, truth.C)});
      if (a.has_twist) {
        worst_wz = std::max({worst_wz, std::fabs(a.twist.w.z() - b.twist.w.z()), std::fabs(a.twist.w.z() - tw.w.z())});
        if (bootstrap) {
          ++bootstrapped;
          worst_v = std::max({worst_v, (a.twist.v - tw.v).norm(), (a.twist.v - b.twist.v).norm()});
        }
      }
      EXPECT_NEAR(a.rms_residual_rad, b.rms_residual_rad, 1e-12);
    }
    std::printf(
        "noise-free %s: %d solves (NOT_CONVERGED on both %d, local minima on both %d), native vs ceres %.2g m %.2g "
        "rad, vs truth %.2g m or rad, w_z %.2g rad/s, v %.2g m/s\n",
        label.c_str(), solved, failed, local_minima, worst_t, worst_r, worst_truth, worst_wz, worst_v);
    EXPECT_GT(solved, 200) << label;
    EXPECT_LE(failed, solved / 50) << label;
    EXPECT_LE(local_minima, solved / 50) << label;
    EXPECT_LT(worst_t, 1e-9) << label;
    EXPECT_LT(worst_r, 1e-9) << label;
    EXPECT_LT(worst_truth, 1e-9) << label;
    EXPECT_LT(worst_wz, 1e-9) << label;
    EXPECT_LT(worst_v, 1e-9) << label;
    if (bootstrap) {
      EXPECT_GT(bootstrapped, 200) << label;
    }
  }
}

TEST(MlRefineBackends, AgreeOnNoisyInput) {
  // sigma = 2" (and one 200" outlier with the Cauchy loss): the same optimum.
  // Ceres stops anywhere within the cost's rounding noise (~1e-7 m, see
  // TinyLm's polish), far below the Cramer-Rao bound (~3e-4 m).
  struct Case {
    const char* motion;
    const char* loss;
    bool moving;
  };
  const Case cases[] = {{"none", "none", false}, {"none", "cauchy", false}, {"none", "huber", false},
                        {"joint", "none", true}, {"history", "none", true}};
  for (const Case& c : cases) {
    // The robust fits are IRLS (linear convergence; with huber and a 200"
    // outlier a third of the solves need more than the default 50 iterations
    // on both backends): room to converge, so that the optima are compared.
    BackendPair bp(c.motion, "analytic", c.loss, std::string(c.loss) == "none" ? "50" : "500");
    std::mt19937_64 rng(31);
    std::normal_distribution<double> g(0, 1);
    double worst_t = 0, worst_r = 0, worst_cov = 0, worst_wz = 0, worst_rms = 0, se_a = 0, se_b = 0;
    int n = 0, failed = 0, failed_native = 0, failed_ceres = 0;
    for (int k = 0; k < 300; ++k) {
      const Pose truth = RandomPose(rng);
      Twist tw;
      if (c.moving) {
        tw.v = Vec3(0.2 * g(rng), 0.2 * g(rng), 0.02 * g(rng));
        tw.w = Vec3(0.01 * g(rng), 0.01 * g(rng), 0.3 * g(rng));
      }
      auto obs = c.moving ? ObservationsMoving(truth, tw, RefCal().omega) : test::ObservationsAt(truth);
      if (obs.size() < 5) continue;
      for (auto& o : obs)
        for (double& th : o.theta) th = WrapTwoPi(th + RefCal().sigma * g(rng));
      if (std::string(c.loss) != "none") obs[1].theta[1] = WrapTwoPi(obs[1].theta[1] + 200 * kArcsec);
      const Pose start = Perturb(truth, rng, 0.01, 0.5 * kDeg);
      auto in = test::InputFor(obs);
      in.prior = &start;
      in.twist = c.moving ? &tw : nullptr;
      SolveResult a, b;
      const SolveStatus sa = bp.native->Solve(in, &a), sb = bp.ceres->Solve(in, &b);
      if (sa != SolveStatus::OK || sb != SolveStatus::OK) {
        // Only one way to fail here: the robust (IRLS) fits converge
        // linearly, and a solve that wanders within the cost's rounding noise
        // for its last iterations may hit max_iterations on one backend only.
        EXPECT_TRUE(sa == SolveStatus::NOT_CONVERGED || sb == SolveStatus::NOT_CONVERGED);
        for (const SolveResult* r : {&a, &b}) {
          if (r->status != SolveStatus::OK) {
            EXPECT_NE(r->message.find("iteration limit"), std::string::npos) << r->message;
          }
        }
        failed_native += sa != SolveStatus::OK;
        failed_ceres += sb != SolveStatus::OK;
        ++failed;
        continue;
      }
      ++n;
      worst_t = std::max(worst_t, (a.pose.T - b.pose.T).norm());
      worst_r = std::max(worst_r, RotationDistance(a.pose.C, b.pose.C));
      worst_cov = std::max(worst_cov, (a.covariance - b.covariance).norm() / b.covariance.norm());
      se_a += (a.pose.T - truth.T).squaredNorm();
      se_b += (b.pose.T - truth.T).squaredNorm();
      ASSERT_EQ(a.has_twist, b.has_twist);
      if (a.has_twist) worst_wz = std::max(worst_wz, std::fabs(a.twist.w.z() - b.twist.w.z()));
      worst_rms = std::max(worst_rms, std::fabs(a.rms_residual_rad / b.rms_residual_rad - 1));
    }
    const double rmse_a = std::sqrt(se_a / n), rmse_b = std::sqrt(se_b / n);
    std::printf("noisy %s/%s: %d solves (NOT_CONVERGED: %d native, %d ceres), native vs ceres %.2g m %.2g rad, covariance "
                "%.2g, w_z %.2g rad/s, rms residual %.2g; RMSE native %.6f mm ceres %.6f mm\n",
                c.motion, c.loss, n, failed_native, failed_ceres, worst_t, worst_r, worst_cov, worst_wz, worst_rms, 1e3 * rmse_a,
                1e3 * rmse_b);
    EXPECT_GT(n, 250);
    EXPECT_LE(failed, n / 50) << c.motion;
    // Relative; the robust fits' rms is not stationary at their optimum.
    EXPECT_LT(worst_rms, std::string(c.loss) == "none" ? 1e-9 : 3e-5) << c.motion << "/" << c.loss;
    EXPECT_LT(worst_t, 3e-7) << c.motion << "/" << c.loss;
    EXPECT_LT(worst_r, 3e-7) << c.motion << "/" << c.loss;
    EXPECT_LT(worst_cov, 1e-5) << c.motion << "/" << c.loss;
    EXPECT_LT(worst_wz, 1e-5) << c.motion << "/" << c.loss;
    EXPECT_NEAR(rmse_a, rmse_b, 1e-4 * rmse_b);
  }
}

TEST(MlRefineBackends, NativeSolveDoesNotAllocate) {
  // After warm-up, a native solve makes no heap allocation (operator new;
  // the native path has no dynamic Eigen matrices) in any mode: frozen, the
  // given twist, the yaw rate, the start-up bootstrap (mode 2), with either
  // derivatives. The Ceres backend does allocate: the counter sees the plugin.
  std::mt19937_64 rng(41);
  std::normal_distribution<double> g(0, 1);
  struct Rev {
    std::vector<Observation> obs;
    Pose start;
    Twist tw;
  };
  std::vector<Rev> revs;
  while (revs.size() < 20) {
    const Pose truth = RandomPose(rng);
    Twist tw;
    tw.v = Vec3(0.3, -0.2, 0.01);
    tw.w = Vec3(0, 0, 0.4);
    Rev r;
    r.obs = ObservationsMoving(truth, tw, RefCal().omega);
    if (r.obs.size() < 6) continue;
    for (auto& o : r.obs)
      for (double& th : o.theta) th = WrapTwoPi(th + RefCal().sigma * g(rng));
    r.start = Perturb(truth, rng, 0.01, 0.5 * kDeg);
    r.tw = tw;
    revs.push_back(r);
  }
  for (const char* backend : {"native", "ceres"}) {
    for (const char* motion : {"none", "history", "joint"}) {
      for (const char* deriv : {"analytic", "auto"}) {
        auto solver = test::MakeSolver("ml_refine", MlOptions(backend, motion, deriv));
        ASSERT_TRUE(solver);
        for (const bool give_twist : {true, false}) {
          SolveResult r;
          r.message.reserve(1024);
          auto solve_all = [&](int* ok, int* boot) {
            for (const Rev& rv : revs) {
              auto in = test::InputFor(rv.obs);
              in.prior = &rv.start;
              in.twist = give_twist ? &rv.tw : nullptr;
              *ok += solver->Solve(in, &r) == SolveStatus::OK;
              *boot += r.has_twist && !give_twist;
            }
          };
          int ok = 0, boot = 0;
          solve_all(&ok, &boot);  // warm-up
          const long before = g_news.load();
          solve_all(&ok, &boot);
          const long news = g_news.load() - before;
          const std::string what = std::string(backend) + " " + motion + " " + deriv + (give_twist ? "" : " no twist");
          EXPECT_EQ(ok, 2 * static_cast<int>(revs.size())) << what;
          if (std::string(motion) != "none" && !give_twist) {
            EXPECT_EQ(boot, ok) << what << ": the moving revolutions must take the bootstrap (mode 2)";
          }
          if (std::string(backend) == "native") {
            EXPECT_EQ(news, 0) << what;
          } else {
            EXPECT_GT(news, 0) << what;
          }
        }
      }
    }
  }
}

}  // namespace
}  // namespace lps
