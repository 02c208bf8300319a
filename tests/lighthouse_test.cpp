// The Lighthouse v2 station model (lps/lighthouse.h) and the site
// configuration (lps/site.h).
#include <lps/lighthouse.h>
#include <lps/model.h>
#include <lps/site.h>

#include <gtest/gtest.h>

#include <random>

namespace lps {
namespace {

std::string SiteFile() { return std::string(LPS_SOURCE_DIR) + "/config/crazyflie_lh2.yaml"; }

// Points in front of a station, within its field of view.
std::vector<Vec3> FrontPoints(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> az(-1.0, 1.0), el(-0.7, 0.7), r(0.5, 6.0);
  std::vector<Vec3> v;
  while (static_cast<int>(v.size()) < n) {
    const double a = az(rng), e = el(rng), d = r(rng);
    const Vec3 q = d * Vec3(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e));
    if (lh2::InReach(q)) v.push_back(q);
  }
  return v;
}

TEST(Lighthouse, IdealAngleIsLpsPlaneModel) {
  // A plane through the rotor axis, n = (0, -cos t, -sin t), d = 0.
  for (const Vec3& q : FrontPoints(500, 1))
    for (int m = 0; m < 2; ++m) {
      const double t = lh2::NominalTilt(m);
      Plane pl;
      pl.n = Vec3(0, -std::cos(t), -std::sin(t));
      pl.d = 0;
      const std::optional<double> th = HitAngle(pl, q);
      ASSERT_TRUE(th.has_value());
      EXPECT_NEAR(WrapPi(*th - lh2::IdealAngle(q, m)), 0.0, 1e-12) << q.transpose() << " sweep " << m;
    }
}

TEST(Lighthouse, RawFromIdealIsTheFirmwareFormulaAndCorrectionInvertsIt) {
  const SiteConfig site = LoadSite(SiteFile());
  for (const auto& tx : site.transmitters)
    for (const Vec3& q : FrontPoints(300, 2)) {
      const double ideal[2] = {lh2::IdealAngle(q, 0), lh2::IdealAngle(q, 1)};
      double raw_fw[2];
      lh2::IdealToRaw(tx.lh2, ideal, raw_fw);
      for (int m = 0; m < 2; ++m) EXPECT_NEAR(raw_fw[m], lh2::RawAngle(q, m, tx.lh2.sweep[m]), 1e-12);
      // raw -> ideal, iterated to convergence: the point's ideal angles.
      double back[2];
      lh2::CorrectAngles(tx.lh2, raw_fw, back, 100, 1e-15);
      EXPECT_NEAR(back[0], ideal[0], 1e-9);
      EXPECT_NEAR(back[1], ideal[1], 1e-9);
      // The firmware's own stopping rule (5 iterations, or updates below
      // 0.5 mrad) stops within its tolerance of the exact inverse: its
      // corrected angles can be up to that far off, which is why LPS models
      // the raw angles.
      double fw[2];
      lh2::CorrectAngles(tx.lh2, raw_fw, fw);
      EXPECT_NEAR(fw[0], ideal[0], 5e-4);
      EXPECT_NEAR(fw[1], ideal[1], 5e-4);
    }
}

TEST(Lighthouse, DirectionFromIdealAnglesIsThePointsDirection) {
  for (const Vec3& q : FrontPoints(200, 3)) {
    const Vec3 d = lh2::DirectionFromIdeal(lh2::IdealAngle(q, 0), lh2::IdealAngle(q, 1));
    EXPECT_NEAR((d.normalized() - q.normalized()).norm(), 0.0, 1e-12);
  }
}

TEST(Lighthouse, GradientMatchesFiniteDifferences) {
  const SiteConfig site = LoadSite(SiteFile());
  const auto& c = site.transmitters[1].lh2;
  for (const lh2::Model model : {lh2::Model::kFirmware, lh2::Model::kFull})
    for (const Vec3& q : FrontPoints(200, 4))
      for (int m = 0; m < 2; ++m) {
        Eigen::RowVector3d g;
        const double a = lh2::RawAngleAndGradient(q, m, c.sweep[m], model, &g);
        EXPECT_NEAR(a, lh2::RawAngle(q, m, c.sweep[m], model), 1e-14);
        for (int k = 0; k < 3; ++k) {
          const double h = 1e-6 * q.norm();
          Vec3 qp = q, qm = q;
          qp[k] += h;
          qm[k] -= h;
          const double fd = (lh2::RawAngle(qp, m, c.sweep[m], model) - lh2::RawAngle(qm, m, c.sweep[m], model)) / (2 * h);
          EXPECT_NEAR(g[k], fd, 1e-7 * (1 + std::abs(fd)));
        }
      }
}

TEST(Lighthouse, FullModelIsTheFirmwaresWithoutCurveAndOgee) {
  const SiteConfig site = LoadSite(SiteFile());
  for (const auto& tx : site.transmitters)
    for (const Vec3& q : FrontPoints(200, 5))
      for (int m = 0; m < 2; ++m) {
        lh2::SweepCalibration c = tx.lh2.sweep[m];
        const double fw = lh2::RawAngle(q, m, c, lh2::Model::kFirmware);
        // The factory curve and ogee bend the planes by up to a few mrad.
        EXPECT_LT(std::abs(lh2::RawAngle(q, m, c, lh2::Model::kFull) - fw), 0.01);
        c.curve = c.ogeemag = 0;
        EXPECT_NEAR(lh2::RawAngle(q, m, c, lh2::Model::kFull), fw, 1e-12);
      }
}

TEST(SiteConfig, ShippedCrazyflieSiteLoads) {
  const SiteConfig s = LoadSite(SiteFile());
  ASSERT_EQ(s.transmitters.size(), 2u);
  ASSERT_EQ(s.bodies.size(), 1u);
  EXPECT_EQ(s.bodies[0].sensors.size(), 4u);
  EXPECT_TRUE(s.bodies[0].imu.present);
  EXPECT_NEAR(s.transmitters[0].period_s, 957000 / 48e6, 1e-12);
  EXPECT_TRUE(IsSiteConfigFile(SiteFile()));
  EXPECT_FALSE(IsSiteConfigFile(std::string(LPS_SOURCE_DIR) + "/config/lps.yaml"));
  // Written and read back: the same values.
  const SiteConfig r = ParseSite(SiteToYaml(s), "<round trip>");
  for (size_t i = 0; i < s.transmitters.size(); ++i) {
    EXPECT_LT((r.transmitters[i].pose.C - s.transmitters[i].pose.C).norm(), 1e-14);  // re-orthonormalised on reading
    EXPECT_EQ((r.transmitters[i].pose.T - s.transmitters[i].pose.T).norm(), 0.0);
    EXPECT_EQ(r.transmitters[i].lh2.sweep[1].gibphase, s.transmitters[i].lh2.sweep[1].gibphase);
    EXPECT_EQ(r.transmitters[i].sigma_rad, s.transmitters[i].sigma_rad);
  }
  EXPECT_EQ(r.bodies[0].sensors[3], s.bodies[0].sensors[3]);
}

std::string ErrorOf(const std::string& text) {
  try {
    ParseSite(text, "site.yaml");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(SiteConfig, ErrorsNameFileLineAndField) {
  const std::string tx =
      "geometry: fixed_transmitters\n"
      "fixed_transmitters:\n"
      "  - id: 0\n"
      "    origin: [0, 0, 2]\n"
      "    rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n";
  const std::string body = "bodies:\n  - id: 1\n    sensors: [[0, 0, 0], [0.03, 0, 0], [0, 0.03, 0]]\n";
  EXPECT_EQ(ErrorOf(tx + body), "");
  EXPECT_EQ(ErrorOf(tx + "    colour: red\n" + body).rfind("site.yaml:6: fixed_transmitters[0].colour: unknown key", 0), 0u)
      << ErrorOf(tx + "    colour: red\n" + body);
  std::string bad = tx;
  bad.replace(bad.find("[0, 1, 0]"), 9, "[0, 2, 0]");
  EXPECT_NE(ErrorOf(bad + body).find("site.yaml:5: fixed_transmitters[0].rotation: not a rotation"), std::string::npos)
      << ErrorOf(bad + body);
  EXPECT_NE(ErrorOf(tx + "bodies:\n  - id: 1\n    sensors: [[0, 0, 0], [0, 0, 0]]\n").find("bodies[0].sensors: expected a list of at least 3"),
            std::string::npos);
  EXPECT_NE(ErrorOf(tx + "    period_s: 5\n" + body).find("fixed_transmitters[0].period_s: must be in"), std::string::npos);
  EXPECT_NE(ErrorOf(tx + body + "tracker:\n  q_accel: -1\n").find("tracker: q_accel and q_ang_accel must be > 0"),
            std::string::npos);
  EXPECT_NE(ErrorOf(tx + body + "tracker:\n  iterations: many\n").find("tracker.iterations: expected an integer, got 'many'"),
            std::string::npos);
  EXPECT_NE(ErrorOf("geometry: moving_transmitter\n").find("geometry: expected fixed_transmitters"), std::string::npos);
  EXPECT_NE(ErrorOf(tx + tx.substr(tx.find("  - id")) + body).find("duplicate transmitter id 0"), std::string::npos);
}

}  // namespace
}  // namespace lps
