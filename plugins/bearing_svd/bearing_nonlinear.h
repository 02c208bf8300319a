// Nonlinear reference for the bearings problem (the bearings paper, eq. 4):
// Ceres minimising sum_i (beta_i - beta_hat_i(x, y, theta))^2 / sigma_i^2
// over (x, y, theta), residuals wrapped to (-pi, pi]. Used by the Table I
// reproduction and the tests as the maximum-likelihood yardstick; not on the
// product's hot path (it allocates, as a user's Ceres problem would).
#pragma once

#include "bearing_svd_core.h"

namespace lps::bearing {

struct NonlinearResult {
  bool converged = false;
  PlanarPose pose;
  int iterations = 0;
  double cost = 0;  // 0.5 sum r_i^2
};

// Starts from `start`. sigma may be null (all 1).
NonlinearResult SolveNonlinear(const Eigen::Vector2d* landmarks, const double* bearings, const double* sigma, int n,
                               const PlanarPose& start);

}  // namespace lps::bearing
