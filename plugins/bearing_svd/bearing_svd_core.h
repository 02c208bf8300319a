// Planar localisation from landmark bearings: the algebra of
//
//   I. Shimshoni, "On Mobile Robot Localization From Landmark Bearings",
//   IEEE Trans. Robot. Autom. 18(6), 2002, doi 10.1109/TRA.2002.805663
//   (the bearings paper, §II-C and §III).
//
// Pure 2-D, no LPS sensor model: landmark positions P_i in the plane, the
// bearings beta_i measured in the robot frame (anticlockwise from the robot's
// x axis), optional per-bearing noise sigma_i. Used by the bearing_svd plugin,
// the Table I reproduction (bench/bearings_table) and the tests.
//
// Conventions. The robot is at P = (x, y) with heading theta, the anticlockwise
// angle of its x axis in the world frame, so a landmark's robot-frame vector is
// M_i = R (P_i - P) with R = Rz(-theta) = [[c, s], [-s, c]] (paper eq. 1) and
// beta_i = atan2(M_iy, M_ix). In LPS terms (types.h, P_n = C P_b + T) a
// yaw-only pose has C = Rz(theta); lps::ToEuler(C).yaw is -theta.
//
// Each bearing gives one homogeneous linear equation A_i . W = 0 in
// W = (cos theta, sin theta, T_x, T_y), T = -R P. The variants (each adds one
// step of the paper's §III to the previous one):
//   initial   A_i = (P_ix - P_iy cot b, P_iy + P_ix cot b, 1, -cot b)       (§II-C)
//   bounded   A_i x sin b: (P_ix sin b - P_iy cos b, P_iy sin b + P_ix cos b,
//             sin b, -cos b)                                                (eq. 6)
//   scaled    bounded rows on landmarks centred on their centroid and divided
//             by the largest distance from it; the result is mapped back
//   weighted  scaled, then each row divided by d_i = sigma_i dA_i/dbeta_i . W
//             and re-solved until the weights settle (criterion below)
// W is the right singular vector of A's smallest singular value. `scaled` and
// `weighted` (the product's path) take it as the eigenvector of the smallest
// eigenvalue of the 4x4 normal matrix A^T A (fixed-size Eigen, no heap, about
// 0.7 us per solve; the re-weighted solves of `weighted` start from the
// previous W and use inverse iteration on a Cholesky factor of the same 4x4 matrix,
// falling back to the full eigen-solve); `initial` and `bounded` work in raw world coordinates,
// where A^T A would lose half the digits (noise-free errors ~1e-8 instead of
// 1e-12), so they use a Jacobi SVD of A itself (V only, fixed maximum size,
// no heap). Scale: W_1^2 + W_2^2 = 1. Sign: cheirality of the
// un-eliminated equations (eq. 2): M_i . (cos b_i, sin b_i) > 0, by majority.
//
// Weighted convergence criterion: after SVD k (k >= 2) the weights 1/d_i are
// recomputed from W_k; the iteration stops when every weight changed by less
// than `weight_tol` (relative) from the weights SVD k used. `svds` counts every
// eigen-solve including the first, unweighted one (the paper's "two
// applications of SVD" is svds == 2).
//
// Degeneracy (the robot on the circle through the landmarks, paper §II-B):
// the null space of A becomes two-dimensional. Detected on the scaled,
// unweighted system (variant-independent, so every variant reports the same
// geometry): second-smallest singular value / largest < `degenerate_ratio`.
#pragma once

#include <Eigen/Core>

#include <string>

namespace lps::bearing {

enum class Variant { kInitial, kBounded, kScaled, kWeighted };
const char* ToString(Variant v);
bool ParseVariant(const std::string& s, Variant* v);

inline constexpr int kMaxBearings = 64;

struct CoreOptions {
  Variant variant = Variant::kWeighted;
  double weight_tol = 1e-3;        // weighted: relative weight change that counts as converged
  int max_svds = 10;               // weighted: give up (NOT_CONVERGED) after this many eigen-solves
  double degenerate_ratio = 1e-6;  // sv2 / sv_max of the scaled system below this => degenerate
  // The check costs one extra eigen-solve for `initial` and `bounded` (free for
  // `scaled` / `weighted`, whose first solve is that system).
  bool check_degeneracy = true;
};

struct PlanarPose {
  double x = 0, y = 0;  // robot position in the world frame
  double theta = 0;     // heading: anticlockwise angle of the robot x axis, (-pi, pi]
};

enum class CoreStatus { kOk, kTooFew, kInvalid, kDegenerate, kNotConverged };
const char* ToString(CoreStatus s);

struct CoreResult {
  CoreStatus status = CoreStatus::kInvalid;
  PlanarPose pose;
  int svds = 0;               // eigen-solves performed (weighted: 2-3 typically)
  // Singular values, ascending: of the variant's system; for `weighted`, sv[0]
  // is the final weighted system's and sv[1..3] the unweighted scaled one's.
  double sv[4] = {0, 0, 0, 0};
  double cond_ratio = -1;     // sv2 / sv_max of the scaled unweighted system (-1: not computed)
  int cheirality_agree = 0;   // bearings whose sign agreed with the chosen W
};

// Solves for the planar pose. `sigma` may be null (all 1; only the weighted
// variant uses it). n must be in [3, kMaxBearings]; bearings in radians, any
// range. Returns result->status. No heap allocation.
CoreStatus SolvePlanar(const Eigen::Vector2d* landmarks, const double* bearings, const double* sigma, int n,
                       const CoreOptions& opt, CoreResult* result);

// Bearing of landmark L seen from pose p (robot frame), in (-pi, pi].
double PredictBearing(const PlanarPose& p, const Eigen::Vector2d& L);

// Planar a-priori covariance over (x, y, theta) from the bearing Jacobian:
// (J^T diag(1/sigma_i^2) J)^-1. Returns false when singular.
bool PlanarCovariance(const PlanarPose& p, const Eigen::Vector2d* landmarks, const double* sigma, int n,
                      Eigen::Matrix3d* cov);

}  // namespace lps::bearing
