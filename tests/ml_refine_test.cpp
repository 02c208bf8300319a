// ml_refine: noise-free recovery, golden vectors, the Cramér–Rao bound, motion
// within a revolution (issue 3 "Must hold"), statuses and options.
#include "test_util.h"

#include <lps/csv.h>
#include <lps/model.h>
#include <lps/pipeline.h>
#include <lps/timing.h>

#include <Eigen/Cholesky>

#include <cstdio>
#include <random>

namespace lps {
namespace {

using test::RefCal;
using test::RefMap;

SolverOptions MlOptions(const std::string& motion, const std::string& deriv = "auto") {
  SolverOptions o("ml_refine");
  o.Set("motion", motion);
  o.Set("derivatives", deriv);
  return o;
}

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

std::vector<Observation> ToObservations(const std::vector<TimingHit>& hits, double omega) {
  std::vector<Observation> obs;
  for (const auto& h : hits) {
    Observation o;
    o.receiver_id = h.receiver_id;
    o.landmark = RefMap().Find(h.receiver_id)->p;
    std::string e;
    EXPECT_TRUE(TimingToAngles(h, omega, &o.theta[0], &o.theta[1], &e)) << e;
    obs.push_back(o);
  }
  return obs;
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

TEST(MlRefine, NoiseFreeAfterClosedForm1000Poses) {
  auto cf = test::MakeSolver("closed_form_3pt");
  for (const char* deriv : {"auto", "analytic"}) {
    auto solver = test::MakeSolver("ml_refine", MlOptions("history", deriv));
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

TEST(MlRefine, NoiseFreeFromPerturbedTruthNeverWrong) {
  // From truth + 2 cm / 1 degree: a start that puts a receiver at the edge of
  // a fan's reach out of it may fail, but only with NOT_CONVERGED, never as a
  // wrong pose.
  auto solver = test::MakeSolver("ml_refine", MlOptions("none"));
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

TEST(MlRefine, AnalyticAndAutomaticDerivativesAgree) {
  // Same optimum on noisy, moving data with the yaw rate estimated jointly.
  auto a = test::MakeSolver("ml_refine", MlOptions("joint", "auto"));
  auto b = test::MakeSolver("ml_refine", MlOptions("joint", "analytic"));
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

TEST(MlRefine, GoldenStaticRevolutionsAfterClosedForm) {
  std::vector<TimedRevolution> revs;
  CsvReadStats st;
  std::string err;
  ASSERT_TRUE(ReadTimingCsv(test::VectorsDir() + "/static/timing.csv", &revs, &st, nullptr, &err)) << err;
  std::map<std::pair<int, int64_t>, Pose> truth;
  ASSERT_TRUE(ReadTruthCsv(test::VectorsDir() + "/static/truth.csv", &truth, &st, nullptr, &err)) << err;
  ASSERT_EQ(revs.size(), 20u);
  auto cf = test::MakeSolver("closed_form_3pt");
  auto ml = test::MakeSolver("ml_refine", MlOptions("none"));
  double worst_cf = 0, worst_ml = 0, worst_r = 0;
  for (const auto& rev : revs) {
    const auto obs = ToObservations(rev.hits, RefCal().omega);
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

TEST(MlRefine, StaticStatisticsReachCramerRaoBound) {
  // sigma = 2", 2000 random poses, chain closed_form_3pt -> ml_refine.
  auto cf = test::MakeSolver("closed_form_3pt");
  auto ml = test::MakeSolver("ml_refine", MlOptions("none"));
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

TEST(MlRefine, DefaultOptionsOnIndependentStaticRevolutionsStayAtBound) {
  // Default motion (history) with no twist given: a static revolution fits,
  // so the start-up bootstrap (velocity + yaw rate) must not kick in.
  auto cf = test::MakeSolver("closed_form_3pt");
  auto ml = test::MakeSolver("ml_refine");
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
MovingRun RunMoving(const std::string& motion, const CircleWeave& path, int revs, int warmup, uint64_t seed) {
  Config cfg = test::ReferenceConfig();
  TransmitterConfig& tx = cfg.transmitters.at(0);
  tx.chain = {"closed_form_3pt", "ml_refine"};
  tx.solver_options["ml_refine"] = MlOptions(motion);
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
    const auto obs = ToObservations(run[k].hits, tx.calib.omega);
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

TEST(MlRefine, MovingTransmitterReachesJointBound) {
  // 0.2 m/s on a 1.5 m circle with a +-12 deg weave of period 6 s: yaw rate
  // 0.133 + 0.22 = up to 0.35 rad/s (20 deg/s), sigma = 2".
  CircleWeave path;
  path.weave = 12 * kDeg;
  const MovingRun joint = RunMoving("joint", path, 310, 10, 77);
  const MovingRun frozen = RunMoving("none", path, 310, 10, 77);
  std::printf(
      "moving 0.2 m/s: joint RMSE %.4f mm (joint CRB %.4f mm, ratio %.3f; static-model CRB %.4f mm), worst %.3f mm; "
      "frozen RMSE %.3f mm (x%.1f static CRB), worst %.3f mm\n",
      1e3 * joint.rmse, 1e3 * joint.bound_joint, joint.rmse / joint.bound_joint, 1e3 * joint.bound_static,
      1e3 * joint.worst, 1e3 * frozen.rmse, frozen.rmse / frozen.bound_static, 1e3 * frozen.worst);
  EXPECT_EQ(joint.used, 300);
  EXPECT_EQ(joint.failures, 0);
  EXPECT_LT(joint.rmse, 1.5 * joint.bound_joint);
  EXPECT_LT(joint.worst, 0.01);
  // The frozen-pose solve on the same data is far off (issue 3: 20-70 x).
  EXPECT_GT(frozen.rmse, 5 * joint.rmse);
}

TEST(MlRefine, GoldenMovingVectors) {
  std::vector<TimedRevolution> revs;
  CsvReadStats st;
  std::string err;
  ASSERT_TRUE(ReadTimingCsv(test::VectorsDir() + "/moving/timing.csv", &revs, &st, nullptr, &err)) << err;
  std::map<std::pair<int, int64_t>, Pose> truth;
  ASSERT_TRUE(ReadTruthCsv(test::VectorsDir() + "/moving/truth.csv", &truth, &st, nullptr, &err)) << err;
  ASSERT_EQ(revs.size(), 60u);
  std::map<std::string, double> worst, rms;
  for (const std::string motion : {"none", "history", "joint"}) {
    Config cfg = test::ReferenceConfig();
    TransmitterConfig& tx = cfg.transmitters.at(0);
    tx.chain = {"closed_form_3pt", "ml_refine"};
    tx.solver_options["ml_refine"] = MlOptions(motion);
    tx.solver_options["closed_form_3pt"] = ClosedFormForMotion();
    auto pipe = Pipeline::Create(test::Plugins(), tx, cfg, &err);
    ASSERT_TRUE(pipe) << err;
    double ss = 0;
    int n = 0;
    for (const auto& rev : revs) {
      const auto obs = ToObservations(rev.hits, tx.calib.omega);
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
    auto ml = test::MakeSolver("ml_refine", MlOptions(motion));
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
      const auto obs = ToObservations(revs[k].hits, RefCal().omega);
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

TEST(MlRefine, Statuses) {
  auto solver = test::MakeSolver("ml_refine");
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

TEST(MlRefine, RobustLossRejectsABadReceiver) {
  SolverOptions o("ml_refine");
  o.Set("motion", "none");
  o.Set("loss", "cauchy");
  o.Set("loss_scale", "3");
  auto robust = test::MakeSolver("ml_refine", o);
  auto plain = test::MakeSolver("ml_refine", MlOptions("none"));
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

TEST(MlRefine, OptionsAreChecked) {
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
}

}  // namespace
}  // namespace lps
