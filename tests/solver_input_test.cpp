// The input rules every solver plugin shares (lps::ValidateInput): one rule for
// revolutions of more than kMaxReceivers receivers, and the rotor speed.
// Parameterised over every plugin in the plugin directory.
#include "test_util.h"

#include <cmath>
#include <limits>

namespace lps {
namespace {

class SolverInput : public ::testing::TestWithParam<std::string> {
 protected:
  // A revolution of n receivers: the reference layout's exact hits repeated
  // with fresh receiver ids (what the solver sees of a large site).
  std::vector<Observation> Revolution(int n) const {
    const Pose pose = Pose::FromQuaternion(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3::UnitZ())), Vec3(2, 3, 1.2));
    const auto base = test::ObservationsAt(pose);
    std::vector<Observation> obs;
    for (int i = 0; i < n; ++i) {
      Observation o = base[static_cast<size_t>(i) % base.size()];
      o.receiver_id = 1000 + i;
      obs.push_back(o);
    }
    return obs;
  }
};

std::vector<std::string> AllPlugins() { return test::Plugins().Available(); }

TEST_P(SolverInput, MoreThanMaxReceiversIsInvalidInputNamingTheCount) {
  auto solver = test::MakeSolver(GetParam());
  ASSERT_TRUE(solver);
  const auto obs = Revolution(kMaxReceivers + 1);
  SolveInput in = test::InputFor(obs);
  const Pose prior = Pose::FromQuaternion(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3::UnitZ())), Vec3(2, 3, 1.2));
  in.prior = &prior;
  SolveResult r;
  EXPECT_EQ(solver->Solve(in, &r), SolveStatus::INVALID_INPUT) << GetParam();
  EXPECT_NE(r.message.find(std::to_string(kMaxReceivers + 1) + " receivers"), std::string::npos) << r.message;
}

TEST_P(SolverInput, RotorSpeedMustBeFiniteAndPositive) {
  auto solver = test::MakeSolver(GetParam());
  ASSERT_TRUE(solver);
  const auto obs = Revolution(6);
  const Pose prior = Pose::FromQuaternion(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3::UnitZ())), Vec3(2, 3, 1.2));
  for (double omega : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    SolveInput in = test::InputFor(obs);
    in.prior = &prior;
    in.omega = omega;
    SolveResult r;
    EXPECT_EQ(solver->Solve(in, &r), SolveStatus::INVALID_INPUT) << GetParam() << " omega " << omega;
    EXPECT_NE(r.message.find("rotor speed"), std::string::npos) << r.message;
  }
}

INSTANTIATE_TEST_SUITE_P(Plugins, SolverInput, ::testing::ValuesIn(AllPlugins()),
                         [](const ::testing::TestParamInfo<std::string>& p) { return p.param; });

}  // namespace
}  // namespace lps
