// closed_form_3pt: pose from three receivers in closed form.
//
// Huang et al., "Accurate 3-D Position and Orientation Method for Indoor Mobile
// Robot Navigation Based on Photoelectric Scanning", IEEE TIM 2015:
//  1. body-frame line of each receiver from its two hit angles (eq. 26, exact
//     with the plane offsets d_m);
//  2. ranges from the angles between the lines and the surveyed
//     inter-landmark distances (eq. 29): a non-central P3P, every real root
//     considered (p3p.h);
//  3. body points on the lines (eq. 28);
//  4. frame alignment from three points (eq. 7-13), projected onto SO(3).
//
// With more than three receivers, the best-conditioned non-collinear triple
// (largest smallest triangle angle sine x area) solves, and all receivers
// score the candidates by hit-angle residual. With exactly three, the prior
// pose (previous stage or tracking) disambiguates; otherwise several
// candidates give AMBIGUOUS.
//
// Motion: with a twist from tracking, the lines are corrected for the
// spin-axis rotation and translation during the revolution
// (lps::BodyLineFromAnglesMoving) and candidates are scored with each hit at
// the pose of its own instant.
//
// Preconditions: >= 3 receivers, a non-collinear triple among them.
// Statuses: INSUFFICIENT_RECEIVERS (< 3), DEGENERATE_GEOMETRY (only collinear
// triples, or degenerate body lines), NOT_CONVERGED (no real solution with
// positive ranges), AMBIGUOUS (3 receivers, several solutions, no prior),
// HIGH_RESIDUAL (pose kept: the best candidate misses the other receivers by
// more than max_residual_rad).
#pragma once

#include <lps/p3p.h>
#include <lps/solver.h>

#include <memory>
#include <string>

namespace lps {

class ClosedForm3pt final : public Solver {
 public:
  struct Options {
    // A triple whose landmark triangle has a smallest angle with sine below
    // this is treated as collinear. The reference landmarks 2-5 are collinear
    // to about 2e-3 (a few mm over metres).
    double collinear_sine = 0.02;
    // Triples tried, best-conditioned first, before giving up.
    int max_triples = 8;
    // With >= 4 receivers: a candidate whose residual RMS exceeds this (rad)
    // does not explain the data. Used to decide that a triple failed. Loose
    // on purpose: a transmitter moving at 0.2 m/s and 20 deg/s yaw rate makes
    // a frozen-pose fit miss by up to ~1e-2 rad, while wrong P3P roots miss by
    // tenths of a radian.
    double max_residual_rad = 0.03;
    // With a prior: candidates within this factor of the best residual count
    // as tied and the one nearest the prior wins.
    double tie_factor = 10.0;

    // Correct the body lines for the motion during the revolution when the
    // pipeline passes a twist from tracking (and a prior pose).
    bool use_twist = true;

    bool IsValid(std::string* error) const;
  };

  explicit ClosedForm3pt(const Options& o) : opt_(o) {}
  static std::unique_ptr<ClosedForm3pt> Create(const SolverOptions& so, std::string* error);
  const char* name() const override { return "closed_form_3pt"; }
  SolveStatus Solve(const SolveInput& in, SolveResult* out) override;

 private:
  Options opt_;
  p3p::RankingCache ranking_;  // the receivers seen last revolution, ranked
  // Candidate scratch: a local array would default-construct kMaxCandidates
  // poses (C = I, T = 0) per solve, ~0.5 us of stores (perf).
  p3p::Candidate cands_[p3p::kMaxCandidates];
};

}  // namespace lps
