// Survey monitoring (docs/calibration.md "Survey
// monitoring"): per receiver, the bias of its hit-angle residuals over the
// tracked poses, a test of that bias against chance, and the displacement of
// the receiver that explains it.
//
// Per revolution with an OK pose (Pipeline::Solve feeds it; the tracker's
// full motion state, else the pose and twist), each hit's residual
// r = theta_measured - theta(L) is evaluated at the pose of its own instant,
// with the Jacobians of theta with respect to the pose (H, 6 columns: the
// docs/model.md perturbation) and to the receiver's landmark (J_k, 3 columns).
// The residuals are projected off the pose directions of that revolution,
// r~ = (I - H (H^T H)^-1 H^T) r, so an error of the reported pose (which
// absorbs part of any one receiver's bias) does not count, and a receiver
// displaced by delta shows as E[r~] = (I - P) J_k delta. Per receiver k and
// revolution (residuals and Jacobians in units of sigma):
//   b_k = J_k^T r~,   A_k = J_k^T (I - P) J_k          (3-vector, 3x3)
// summed per block of `block_s` over a sliding window of `window_s` (n =
// window_s / block_s blocks). With independent Gaussian hit noise, sums over
// a span of blocks in which the receiver is displaced by delta have
// b ~ N(A delta, A): the least-squares displacement is delta^ = A^-1 b, and
// T = b^T A^-1 b (the generalised likelihood ratio, 2 log, of "k moved by
// delta" against "none moved") is chi^2 with rank(A) (<= 3) degrees of
// freedom when the receiver has not moved. A move starts inside the window,
// and the blocks before it have E[b] = 0: summed with the others they are
// not that model (their A dilutes the moved receiver's fit more than a
// neighbour's; in the reference layout enough to name the neighbour). So at
// the end of every block, each receiver's T is the largest over the n spans
// ending then (the last 1 .. n blocks: the GLR maximised over the onset, to
// a block), compared with the chi^2 quantile at 1 - false_alarm / n (so the
// test of the n spans is at false_alarm); the receiver with the largest T is
// flagged when the span of its T has min_hits, T is above its threshold, and
// it beats every other receiver's T by attribution_margin (one per block: a
// displaced receiver also biases its neighbours' r~ through the projection,
// less than its own), or, after ambiguous_blocks such tests in a row
// without the margin, flagged anyway and marked ambiguous. Every flag lists
// the receivers whose T comes close (alternatives): receivers on one line
// explain each other's moves. A flagged
// receiver's hits are left out of the monitor from then on, and (action:
// exclude) out of the solve. Hits whose |r| exceeds outlier_sigma are left out
// of the sums (outliers); a receiver whose hits in the window are mostly
// beyond it (a displacement far above the gate) is flagged for that, its
// displacement from the sums over every hit.
//
// Hot path: Add() allocates nothing (buffers sized by the constructor). Never
// throws.
#pragma once

#include <lps/calibration.h>
#include <lps/solver.h>
#include <lps/types.h>

#include <Eigen/Core>
#include <array>
#include <string>
#include <unordered_map>
#include <vector>

namespace lps {

struct MonitoringOptions {
  bool enabled = true;
  // exclude: a flagged receiver is left out of solving until the survey is
  // refreshed (a configuration reload that rebuilds the pipeline); report:
  // flagged and reported only.
  // Default report: the poses are unchanged by monitoring unless asked.
  enum class Action { kExclude, kReport };
  Action action = Action::kReport;
  // Residual sums over this long (a whole number of blocks). 10 s, the
  // time a move must be flagged in: the test over the onset span then has
  // every block since the move when the time is up. Against 5 s it adds the
  // moves of far receivers seen only over longer spans (reference layout,
  // receivers 1 and 6, 0.5 mm: 9 of 20 flagged within 10 s against 6 of 20;
  // noise-free, 120 of 200 directions against 90) and changes nothing else.
  double window_s = 10.0;
  double block_s = 1.0;        // the test runs at the end of each block
  // Per test (one receiver, one block) probability of flagging a receiver
  // that has not moved, under the model (independent Gaussian noise of the
  // configured sigma). 1e-9: with 6 receivers, 3600 tests in 10 minutes.
  double false_alarm = 1e-9;
  int min_hits = 60;           // a receiver is tested with at least this many hits in the window
  double outlier_sigma = 25;   // |residual| above this many sigma: the hit is left out of the sums
  double max_outlier_fraction = 0.5;  // more of a receiver's window hits beyond outlier_sigma: flagged
  int min_receivers = 4;       // revolutions with fewer usable receivers are not used
  // The flagged receiver's T must exceed every other receiver's by this much
  // (2 log of the likelihood ratio of the two hypotheses; 20: e^10 to 1).
  double attribution_margin = 20;
  // When the largest T exceeds its threshold but not the next receiver's by
  // attribution_margin in this many tests in a row, its receiver is flagged
  // anyway, marked ambiguous (receivers on one line explain each other's
  // moves; waiting longer may not separate them). 0: flag only with the margin.
  int ambiguous_blocks = 3;
  // Every flag lists as alternatives the other receivers whose move explains
  // the bias almost as well: T at least this fraction of the flagged one's.
  // In a layout with receivers on one line the flag names the neighbour of
  // the moved receiver about as often as itself; the list says so.
  double alternative_ratio = 0.9;

  bool IsValid(std::string* why) const;  // *why names the field
};

struct SurveyFlag {
  int receiver_id = 0;
  Vec3 displacement = Vec3::Zero();  // m, N frame: the least-squares displacement over the span of T
  double statistic = 0;              // T = b^T A^-1 b over its span (the last blocks of the window)
  double threshold = 0;              // chi^2 quantile it exceeded (dof = rank of A)
  double second_statistic = 0;       // the next receiver's T in that test
  Mat3 information = Mat3::Zero();   // A over the span (1/m^2): the displacement's covariance is its inverse
  int dof = 0;
  int hits = 0;                      // in the span (in the window when flagged for outliers)
  double outlier_fraction = 0;       // of those hits, beyond outlier_sigma
  bool outliers = false;             // flagged for its outlier fraction rather than T
  double t_s = 0;                    // the pipeline's time (strobe seconds) of the test
  double since_s = 0;                // start of the span of T (the move's onset, to a block): t_s - span
  bool excluded = false;             // left out of solving (action: exclude)
  // After the flag, for window_s, the receiver's residuals are measured at
  // the poses of the other receivers alone (it is out of the projection, and
  // out of the solve with action: exclude), free of the pose's absorption of
  // its bias: then displacement and information are replaced by that fit.
  bool measured = false;
  // The other receivers whose move explains the bias almost as well (T at
  // least alternative_ratio x this one's, or within attribution_margin of
  // it; largest T first, at most
  // kMaxAlternatives); ambiguous: flagged without attribution_margin over
  // the next (ambiguous_blocks tests in a row).
  static constexpr int kMaxAlternatives = 4;
  std::array<int, kMaxAlternatives> alternatives{};
  int alternative_count = 0;
  bool ambiguous = false;
};

// Motion of the transmitter over a revolution, from the strobe t0:
// T(t) = T0 + v t + a t^2/2, C(t) = Exp(w t + alpha t^2/2) C0 (N axes).
struct RevolutionMotion {
  Pose pose;
  Vec3 v = Vec3::Zero(), w = Vec3::Zero(), a = Vec3::Zero(), alpha = Vec3::Zero();
};

struct ReceiverMonitorState {
  int receiver_id = 0;
  double statistic = 0;  // T at the last test (0 before)
  int dof = 0;
  int hits = 0;          // in the span of T at the last test
  Vec3 displacement = Vec3::Zero();
  bool flagged = false;
};

class SurveyMonitor {
 public:
  // opt must be valid; the landmarks are those the pipeline solves with.
  SurveyMonitor(const MonitoringOptions& opt, const TransmitterCalibration& cal, const LandmarkMap& map);

  // One revolution with an OK pose (t: strobe time, s; motion at t).
  void Add(const Observation* obs, int n, double omega, double t, const RevolutionMotion& m);

  bool IsExcluded(int receiver_id) const {
    if (opt_.action != MonitoringOptions::Action::kExclude) return false;
    const auto it = index_.find(receiver_id);
    return it != index_.end() && rx_[it->second].flagged;
  }
  bool any_excluded() const { return opt_.action == MonitoringOptions::Action::kExclude && !flags_.empty(); }

  // Every flag raised so far, in order (at most one per receiver).
  const std::vector<SurveyFlag>& flags() const { return flags_; }
  // Flags not yet taken by the caller (the node logs them and puts them in
  // health): flags()[reported() .. size()).
  // revision(): changes when a flag is raised or its displacement measured.
  size_t reported() const { return reported_; }
  uint64_t revision() const { return revision_; }
  bool Unreported() const { return reported_revision_ != revision_; }
  void MarkReported() {
    reported_ = flags_.size();
    reported_revision_ = revision_;
  }

  std::vector<ReceiverMonitorState> State() const;  // not the hot path
  const MonitoringOptions& options() const { return opt_; }
  double threshold(int dof) const { return dof >= 1 && dof <= 3 ? threshold_[dof] : 0; }
  int revolutions_used() const { return revolutions_used_; }
  int tests() const { return tests_; }
  double max_ratio() const { return max_ratio_; }  // largest T / threshold of any test so far

 private:
  struct Sums {
    Mat3 A = Mat3::Zero();
    Vec3 b = Vec3::Zero();
    Mat3 A_all = Mat3::Zero();  // every hit, outliers too
    Vec3 b_all = Vec3::Zero();
    int hits = 0, outliers = 0;
    void Clear() { *this = Sums(); }
    void Add(const Sums& s) {
      A += s.A, b += s.b, A_all += s.A_all, b_all += s.b_all;
      hits += s.hits, outliers += s.outliers;
    }
  };
  struct Receiver {
    int id = 0;
    Vec3 landmark = Vec3::Zero();
    bool flagged = false;
    Sums current;               // the block being filled
    Sums window;                // EndBlock: the window's sums
    Sums span;                  // EndBlock: the sums of the span of T (the window's last span_blocks)
    int span_blocks = 0;
    std::vector<Sums> ring;     // the window's finished blocks
    ReceiverMonitorState last;  // of the last test
    Eigen::Matrix<double, 6, 3> M = Eigen::Matrix<double, 6, 3>::Zero();  // Add() scratch: H^T J
    bool touched = false;
    int flag = -1;               // index into flags_ once flagged
    bool measuring = false;      // after the flag, until measure_end
    double measure_end = 0;
    Mat3 mA = Mat3::Zero();      // the measurement's sums
    Vec3 mb = Vec3::Zero();
    int mhits = 0;
  };
  // T and displacement of sums over the window (pseudo-inverse of A on its
  // well-determined eigen-directions); returns the dof.
  int Test(const Mat3& A, const Vec3& b, double* T, Vec3* delta) const;
  void EndBlock(double t);

  MonitoringOptions opt_;
  TransmitterCalibration cal_;
  std::unordered_map<int, int> index_;  // receiver id -> rx_
  std::vector<Receiver> rx_;
  int blocks_ = 1;        // per window
  int ring_pos_ = 0, ring_filled_ = 0;
  bool have_block_ = false;
  long long block_ = 0;   // index of the current block (floor(t / block_s))
  double threshold_[4] = {0, 0, 0, 0};
  std::vector<SurveyFlag> flags_;
  size_t reported_ = 0;
  uint64_t revision_ = 0, reported_revision_ = 0;
  int revolutions_used_ = 0, tests_ = 0;
  double max_ratio_ = 0;
  int tie_blocks_ = 0;  // tests in a row whose best T was over threshold but within the margin

  // Per-revolution scratch (sized for kMaxReceivers, repeats allowed twice).
  struct Row {
    int rx;          // index into rx_
    double r;        // residual / sigma
    Eigen::Matrix<double, 1, 6> h;  // pose Jacobian / sigma
    Eigen::RowVector3d j;           // landmark Jacobian / sigma
    bool outlier;
    bool probe;  // a flagged receiver being measured: not in the pose projection
  };
  std::vector<Row> rows_;
  std::vector<int> touched_;
};

}  // namespace lps
