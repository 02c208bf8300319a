// The fixed-transmitter measurement model of both kinds (lps/fixed_model.h)
// and sites of wMPS-plane transmitters: gradients against differences,
// lines through the points the angles put a receiver on, the YAML.
#include <lps/fixed_model.h>
#include <lps/site.h>

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

namespace lps {
namespace {

// Two transmitters: a Lighthouse v2 station as shipped, and a wMPS
// transmitter with the reference planes of config/lps.yaml.
const char* kWmpsSite = R"(geometry: fixed_transmitters
fixed_transmitters:
  - id: 3
    model: wmps
    period_s: 0.033333333333333333
    sigma_mrad: 0.01
    origin: [0, 0, 2]
    rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    planes:
      - {a: 0.0, b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409, c: 0.57245549, d: 0.0027458}
    elevation_limits_deg: [-60, 60]
  - id: 4
    model: wmps
    period_s: 0.033333333333333333
    origin: [4, 0, 2]
    rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    planes:
      - {a: 0.0, b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409, c: 0.57245549, d: 0.0027458}
bodies:
  - id: 1
    sensors: [[0.2, 0, 0], [-0.2, 0.1, 0], [0, -0.2, 0.1], [0.05, 0.15, -0.1]]
)";

SiteConfig Lh2Site() { return LoadSite(std::string(LPS_SOURCE_DIR) + "/config/crazyflie_lh2.yaml"); }

class FixedModel : public ::testing::TestWithParam<int> {
 protected:
  SiteConfig site_ = GetParam() == 0 ? Lh2Site() : ParseSite(kWmpsSite, "<wmps site>");
  const FixedTransmitter& tx() const { return site_.transmitters[0]; }
  // Points in reach of both sweeps, in the transmitter's frame.
  std::vector<Vec3> Points() const {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<Vec3> out;
    while (out.size() < 50) {
      const Vec3 q = GetParam() == 0 ? Vec3(2.5 + u(rng), 1.2 * u(rng), 1.2 * u(rng))
                                     : Vec3(3 * u(rng), 3 * u(rng), -1.0 + 0.8 * u(rng));
      if (FixedInReach(tx(), q, 0) && FixedInReach(tx(), q, 1)) out.push_back(q);
    }
    return out;
  }
};

TEST_P(FixedModel, GradientMatchesCentralDifferences) {
  for (const Vec3& q : Points())
    for (int m = 0; m < 2; ++m) {
      double a;
      Eigen::RowVector3d g;
      ASSERT_TRUE(FixedAngle(tx(), q, m, &a, &g));
      double plain;
      ASSERT_TRUE(FixedAngle(tx(), q, m, &plain));
      EXPECT_NEAR(a, plain, 1e-12);
      const double h = 1e-6;
      for (int k = 0; k < 3; ++k) {
        Vec3 qp = q, qm = q;
        qp(k) += h, qm(k) -= h;
        double ap, am;
        ASSERT_TRUE(FixedAngle(tx(), qp, m, &ap) && FixedAngle(tx(), qm, m, &am));
        EXPECT_NEAR(g(k), WrapPi(ap - am) / (2 * h), 1e-6 * (1 + std::fabs(g(k))));
      }
    }
}

TEST_P(FixedModel, AnglesPutThePointOnTheirLine) {
  for (const Vec3& q : Points()) {
    double a[2];
    ASSERT_TRUE(FixedAngle(tx(), q, 0, &a[0]) && FixedAngle(tx(), q, 1, &a[1]));
    Vec3 o, u;
    ASSERT_TRUE(FixedLine(tx(), a, &o, &u));
    EXPECT_NEAR(u.norm(), 1.0, 1e-12);
    // Distance of q from the line.
    const Vec3 d = (q - o) - u * u.dot(q - o);
    EXPECT_LT(d.norm(), 1e-7 * (1 + q.norm())) << q.transpose();
  }
}

TEST_P(FixedModel, OutOfReachIsNoAngle) {
  double a = 123;
  // Behind a Lighthouse station; above a wMPS fan's elevation limit.
  const Vec3 q = GetParam() == 0 ? Vec3(-2, 0.1, 0.1) : Vec3(0.1, 0.1, 3);
  EXPECT_FALSE(FixedAngle(tx(), q, 0, &a));
  EXPECT_EQ(a, 123);
  EXPECT_FALSE(FixedAngle(tx(), Vec3(1, 0, 0), 2, &a));  // no sweep 2
}

INSTANTIATE_TEST_SUITE_P(Models, FixedModel, ::testing::Values(0, 1),
                         [](const ::testing::TestParamInfo<int>& i) { return i.param == 0 ? "lighthouse2" : "wmps"; });

TEST(WmpsSite, ParsesAndWritesBack) {
  const SiteConfig s = ParseSite(kWmpsSite, "<wmps site>");
  ASSERT_EQ(s.transmitters.size(), 2u);
  const FixedTransmitter& t = s.transmitters[0];
  EXPECT_EQ(t.model, FixedTransmitter::Model::kWmpsPlanes);
  EXPECT_NEAR(t.planes[1].d, 0.0027458, 1e-15);
  EXPECT_NEAR(t.elevation_max, 60 * kDeg, 1e-15);
  EXPECT_EQ(t.sweep_phase[0], 0.0);
  EXPECT_EQ(t.sweep_phase[1], 0.0);
  EXPECT_NEAR(t.sigma_rad, 1e-5, 1e-18);
  const SiteConfig r = ParseSite(SiteToYaml(s), "<round trip>");
  ASSERT_EQ(r.transmitters.size(), 2u);
  for (size_t k = 0; k < 2; ++k) {
    EXPECT_EQ(r.transmitters[k].model, FixedTransmitter::Model::kWmpsPlanes);
    for (int m = 0; m < 2; ++m) {
      EXPECT_EQ(r.transmitters[k].planes[m].n, s.transmitters[k].planes[m].n);
      EXPECT_EQ(r.transmitters[k].planes[m].d, s.transmitters[k].planes[m].d);
    }
    EXPECT_EQ(r.transmitters[k].elevation_min, s.transmitters[k].elevation_min);
  }
}

std::string ErrorOf(const std::string& yaml) {
  try {
    ParseSite(yaml, "site.yaml");
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

std::string Replace(std::string s, const std::string& a, const std::string& b) {
  const size_t i = s.find(a);
  EXPECT_NE(i, std::string::npos) << a;
  if (i != std::string::npos) s.replace(i, a.size(), b);
  return s;
}

TEST(WmpsSite, BadInputNamesFileLineAndField) {
  const std::string base = kWmpsSite;
  struct Case {
    std::string yaml, expect;
  };
  const Case cases[] = {
      {Replace(base, "    model: wmps\n    period_s: 0.033333333333333333\n    sigma_mrad",
               "    model: wmps\n    use_factory_terms: true\n    period_s: 0.033333333333333333\n    sigma_mrad"),
       "use_factory_terms"},
      {Replace(base, "{a: 0.0, b: -0.79452674, c: 0.60722917, d: 0.0}\n      - {a: -0.81989998",
               "{a: 0.0, b: -0.7, c: 0.60722917, d: 0.0}\n      - {a: -0.81989998"),
       "planes[0]"},
      {Replace(base, "    elevation_limits_deg: [-60, 60]", "    elevation_limits_deg: [60, -60]"), "elevation_limits_deg"},
      {Replace(base, "model: wmps", "model: igps"), "expected lighthouse2 or wmps"},
  };
  for (const auto& c : cases) {
    const std::string e = ErrorOf(c.yaml);
    EXPECT_NE(e.find("site.yaml"), std::string::npos) << e;
    EXPECT_NE(e.find(c.expect), std::string::npos) << e;
    EXPECT_NE(e.find(":"), std::string::npos) << e;
  }
  // A wmps transmitter without its planes.
  std::string no_planes = base;
  const size_t a = no_planes.find("    planes:"), b = no_planes.find("    elevation_limits_deg");
  no_planes.erase(a, b - a);
  EXPECT_NE(ErrorOf(no_planes).find("planes"), std::string::npos) << ErrorOf(no_planes);
}

}  // namespace
}  // namespace lps
