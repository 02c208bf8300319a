// Solver status: never a silent wrong pose (docs/solvers.md).
#pragma once

#include <string>

namespace lps {

enum class SolveStatus {
  OK = 0,
  INSUFFICIENT_RECEIVERS,  // fewer receivers than the solver needs
  DEGENERATE_GEOMETRY,     // the receivers seen cannot determine the pose (collinear, coplanar, ambiguity circle)
  NOT_CONVERGED,           // an iterative method stopped without meeting its tolerances
  INVALID_INPUT,           // NaN, negative intervals, unknown ids, malformed samples
  AMBIGUOUS,               // several poses explain the data equally well and nothing disambiguates them
  HIGH_RESIDUAL,           // a pose was found but its residual is far above what sigma predicts (pose kept)
  INTERNAL_ERROR,          // a bug or an unexpected numerical failure
};

const char* ToString(SolveStatus s);
// Returns false for an unknown name.
bool FromString(const std::string& name, SolveStatus* s);
// True for statuses that carry a usable pose (OK and HIGH_RESIDUAL, the latter flagged).
inline bool HasPose(SolveStatus s) { return s == SolveStatus::OK || s == SolveStatus::HIGH_RESIDUAL; }

}  // namespace lps
