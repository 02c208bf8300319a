#include <lps/model.h>
#include <lps/so3.h>
#include <lps/survey_monitor.h>
#include <lps/tracker.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>

namespace lps {

bool MonitoringOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(block_s > 0 && block_s <= 60)) return fail("block_s: must be in (0, 60] s");
  if (!(window_s >= block_s && window_s <= 600)) return fail("window_s: must be in [block_s, 600] s");
  if (std::fabs(window_s / block_s - std::round(window_s / block_s)) > 1e-6)
    return fail("window_s: must be a whole number of block_s");
  if (!(false_alarm > 0 && false_alarm <= 0.01)) return fail("false_alarm: must be in (0, 0.01]");
  if (min_hits < 6 || min_hits > 1000000) return fail("min_hits: must be in [6, 1000000]");
  if (!(outlier_sigma >= 3 && outlier_sigma <= 1e6)) return fail("outlier_sigma: must be in [3, 1e6]");
  if (!(max_outlier_fraction > 0 && max_outlier_fraction <= 1))
    return fail("max_outlier_fraction: must be in (0, 1]");
  if (min_receivers < 4 || min_receivers > kMaxReceivers)
    return fail("min_receivers: must be in [4, 64] (the pose takes 6 of the revolution's hits)");
  if (!(attribution_margin >= 0 && attribution_margin <= 1e9)) return fail("attribution_margin: must be in [0, 1e9]");
  if (ambiguous_blocks < 0 || ambiguous_blocks > 3600) return fail("ambiguous_blocks: must be in [0, 3600]");
  if (!(alternative_ratio > 0 && alternative_ratio <= 1)) return fail("alternative_ratio: must be in (0, 1]");
  return true;
}

SurveyMonitor::SurveyMonitor(const MonitoringOptions& opt, const TransmitterCalibration& cal, const LandmarkMap& map)
    : opt_(opt), cal_(cal) {
  blocks_ = std::max(1, static_cast<int>(std::lround(opt_.window_s / opt_.block_s)));
  for (const auto& l : map.all()) {
    Receiver r;
    r.id = l.id;
    r.landmark = l.p;
    r.ring.assign(static_cast<size_t>(blocks_), Sums());
    r.last.receiver_id = l.id;
    index_[l.id] = static_cast<int>(rx_.size());
    rx_.push_back(r);
  }
  // T is the largest of up to `blocks_` spans' statistics (EndBlock): each
  // at false_alarm / blocks_, so that the test's is at most false_alarm.
  const double p = 1.0 - std::clamp(opt_.false_alarm / blocks_, 1e-15, 0.5);
  for (int k = 1; k <= 3; ++k) threshold_[k] = Tracker::ChiSquareQuantile(k, p);
  flags_.reserve(rx_.size());
  rows_.reserve(4 * static_cast<size_t>(kMaxReceivers));
  touched_.reserve(rx_.size());
}

std::vector<ReceiverMonitorState> SurveyMonitor::State() const {
  std::vector<ReceiverMonitorState> s;
  for (const auto& r : rx_) {
    ReceiverMonitorState x = r.last;
    x.flagged = r.flagged;
    s.push_back(x);
  }
  return s;
}

int SurveyMonitor::Test(const Mat3& A, const Vec3& b, double* T, Vec3* delta) const {
  Eigen::SelfAdjointEigenSolver<Mat3> es(0.5 * (A + A.transpose()));
  const Vec3 lam = es.eigenvalues();
  const double lmax = lam(2);
  *T = 0;
  delta->setZero();
  if (!(lmax > 0) || !std::isfinite(lmax)) return 0;
  // Directions the window determines to better than 10 mm (A in 1/m^2), and
  // not numerically null.
  const double floor = std::max(1e-9 * lmax, 1e4);
  int dof = 0;
  for (int i = 0; i < 3; ++i) {
    if (!(lam(i) > floor)) continue;
    const Vec3 u = es.eigenvectors().col(i);
    const double c = u.dot(b);
    *T += c * c / lam(i);
    *delta += u * (c / lam(i));
    ++dof;
  }
  return dof;
}

void SurveyMonitor::EndBlock(double t) {
  for (auto& r : rx_) {
    if (!r.measuring || t < r.measure_end - 1e-9) continue;
    r.measuring = false;
    SurveyFlag& f = flags_[static_cast<size_t>(r.flag)];
    double T = 0;
    Vec3 d;
    const int dof = Test(r.mA, r.mb, &T, &d);
    if (dof == 3 && r.mhits >= opt_.min_hits) {
      f.displacement = d;
      f.information = r.mA;
      f.measured = true;
      ++revision_;
    }
  }
  for (auto& r : rx_) {
    r.ring[static_cast<size_t>(ring_pos_)] = r.current;
    r.current.Clear();
  }
  ring_pos_ = (ring_pos_ + 1) % blocks_;
  ring_filled_ = std::min(ring_filled_ + 1, blocks_);
  // The receiver whose displacement explains the residuals best (largest
  // T: the generalised likelihood ratio of "k moved" against "none moved"),
  // flagged when it exceeds its threshold and beats every other receiver's
  // explanation by attribution_margin (T_best - T_second: 2 log of the
  // likelihood ratio between the two hypotheses). Right after a move all
  // receivers' T rise (one revolution's geometry confounds them); the
  // geometry changing over the window separates them.
  int best = -1, gated = -1;
  double best_T = 0, second_T = 0, best_ratio = 0;
  for (int k = 0; k < static_cast<int>(rx_.size()); ++k) {
    Receiver& r = rx_[k];
    if (r.flagged) continue;
    // The spans ending now, newest block first: span i is the window's last
    // i + 1 blocks. A move starts at some time inside the window; before it
    // the receiver's residuals are unbiased, and summing them into A (not b)
    // underweights the moved receiver's explanation against its neighbours'
    // (in the reference layout enough to name a neighbour). So T is the
    // largest over the spans (the GLR over the onset, to a block); the
    // receiver can be flagged when the span of its T has min_hits.
    Sums w, span;
    double T = 0;
    Vec3 d = Vec3::Zero();
    int dof = 0, span_blocks = 0;
    bool have = false;
    for (int i = 0; i < blocks_; ++i) {
      const Sums& s = r.ring[static_cast<size_t>((ring_pos_ - 1 - i + 2 * blocks_) % blocks_)];
      w.Add(s);
      const bool fresh = i == 0 || s.hits + s.outliers > 0;  // else the same span as the last
      if (!fresh || w.hits < 6) continue;
      double Ti = 0;
      Vec3 di;
      const int dofi = Test(w.A, w.b, &Ti, &di);
      if (dofi == 0 || (have && !(Ti > T))) continue;
      T = Ti, d = di, dof = dofi, span = w, span_blocks = i + 1, have = true;
    }
    r.window = w;
    const int total = w.hits + w.outliers;
    const double frac = total > 0 ? static_cast<double>(w.outliers) / total : 0.0;
    if (total >= opt_.min_hits && frac > opt_.max_outlier_fraction) {
      // Mostly beyond the outlier gate: moved far, or broken; the
      // displacement from every hit of the window.
      r.last.hits = w.hits;
      r.last.dof = Test(w.A_all, w.b_all, &r.last.statistic, &r.last.displacement);
      r.span_blocks = blocks_;
      ++tests_;
      if (gated < 0 || frac > static_cast<double>(rx_[gated].window.outliers) /
                                  (rx_[gated].window.hits + rx_[gated].window.outliers))
        gated = k;
      continue;
    }
    // Every receiver with hits competes (an untested one could be the
    // moved one); only one with min_hits can be flagged.
    r.last.statistic = T;
    r.last.dof = dof;
    r.last.displacement = d;
    r.last.hits = have ? span.hits : w.hits;
    r.span = span;
    r.span_blocks = span_blocks;
    if (dof == 0) continue;
    const double ratio = T / threshold_[dof];
    const bool testable = span.hits >= opt_.min_hits;
    if (testable) {
      ++tests_;
      max_ratio_ = std::max(max_ratio_, ratio);
    }
    if (T > best_T) {
      second_T = best_T;
      best_T = T;
      best = k;
      best_ratio = testable ? ratio : 0;
    } else if (T > second_T) {
      second_T = T;
    }
  }
  bool by_outliers = false, ambiguous = false;
  if (gated >= 0) {
    best = gated;
    by_outliers = true;
  } else if (best < 0 || best_ratio <= 1) {
    tie_blocks_ = 0;
    return;
  } else if (best_T - second_T < opt_.attribution_margin) {
    // Over threshold, but another receiver's move explains it about as well.
    if (opt_.ambiguous_blocks == 0 || ++tie_blocks_ < opt_.ambiguous_blocks) return;
    ambiguous = true;
  }
  tie_blocks_ = 0;
  Receiver& r = rx_[best];
  r.flagged = true;
  SurveyFlag f;
  f.receiver_id = r.id;
  f.displacement = r.last.displacement;
  f.statistic = r.last.statistic;
  f.dof = r.last.dof;
  f.threshold = threshold(r.last.dof);
  f.second_statistic = by_outliers ? 0 : second_T;
  const Sums& w = by_outliers ? r.window : r.span;
  f.information = by_outliers ? w.A_all : w.A;
  f.hits = w.hits + w.outliers;
  f.outlier_fraction = f.hits > 0 ? static_cast<double>(w.outliers) / f.hits : 0.0;
  f.outliers = by_outliers;
  f.t_s = t;
  f.since_s = t - r.span_blocks * opt_.block_s;
  f.excluded = opt_.action == MonitoringOptions::Action::kExclude;
  f.ambiguous = ambiguous;
  if (!by_outliers) {
    // Alternatives, largest T first (insertion into a fixed array).
    int alt[SurveyFlag::kMaxAlternatives];
    int n_alt = 0;
    for (int k = 0; k < static_cast<int>(rx_.size()); ++k) {
      const Receiver& x = rx_[k];
      const bool close = x.last.statistic >= opt_.alternative_ratio * f.statistic ||
                         x.last.statistic > f.statistic - opt_.attribution_margin;
      if (k == best || x.flagged || x.last.dof == 0 || !close) continue;
      int pos = n_alt;
      while (pos > 0 && rx_[alt[pos - 1]].last.statistic < x.last.statistic) --pos;
      if (pos >= SurveyFlag::kMaxAlternatives) continue;
      for (int q = std::min(n_alt, SurveyFlag::kMaxAlternatives - 1); q > pos; --q) alt[q] = alt[q - 1];
      alt[pos] = k;
      n_alt = std::min(n_alt + 1, SurveyFlag::kMaxAlternatives);
    }
    for (int q = 0; q < n_alt; ++q) f.alternatives[q] = rx_[alt[q]].id;
    f.alternative_count = n_alt;
  }
  r.flag = static_cast<int>(flags_.size());
  r.measuring = true;
  r.measure_end = t + opt_.window_s;
  r.mA.setZero();
  r.mb.setZero();
  r.mhits = 0;
  flags_.push_back(f);  // reserved: one per receiver
  ++revision_;
  // The other receivers' sums carry some of its bias (through the pose
  // projection): they start again without it.
  for (auto& x : rx_) {
    for (auto& s : x.ring) s.Clear();
    x.current.Clear();
  }
  ring_filled_ = 0;
}

void SurveyMonitor::Add(const Observation* obs, int n, double omega, double t, const RevolutionMotion& m) {
  if (!opt_.enabled || n <= 0 || !(omega > 0) || !std::isfinite(t)) return;
  const long long blk = static_cast<long long>(std::floor(t / opt_.block_s));
  if (!have_block_) {
    block_ = blk;
    have_block_ = true;
  } else if (blk < block_) {
    // Time went backwards (a restarted source): start the sums again.
    for (auto& x : rx_) {
      for (auto& s : x.ring) s.Clear();
      x.current.Clear();
    }
    ring_filled_ = 0;
    block_ = blk;
  } else if (blk > block_) {
    EndBlock(static_cast<double>(block_ + 1) * opt_.block_s);
    // Blocks without revolutions (a gap): empty, not tested.
    for (long long b = block_ + 1; b < blk && b < block_ + 1 + blocks_; ++b) {
      for (auto& x : rx_) x.ring[static_cast<size_t>(ring_pos_)].Clear();
      ring_pos_ = (ring_pos_ + 1) % blocks_;
    }
    block_ = blk;
  }

  const double inv_sigma = 1.0 / cal_.sigma;
  rows_.clear();
  for (int i = 0; i < n && rows_.size() + 2 <= rows_.capacity(); ++i) {
    const auto it = index_.find(obs[i].receiver_id);
    if (it == index_.end()) continue;
    const int k = it->second;
    if (rx_[k].flagged && !rx_[k].measuring) continue;
    const bool probe = rx_[k].flagged;
    const Vec3& L = rx_[k].landmark;
    for (int p = 0; p < 2; ++p) {
      const double dt = obs[i].theta[p] / omega;
      const Mat3 C = so3::Exp(m.w * dt + m.alpha * (0.5 * dt * dt)) * m.pose.C;
      const Vec3 T = m.pose.T + m.v * dt + m.a * (0.5 * dt * dt);
      const Vec3 y = L - T;
      const Vec3 pb = C.transpose() * y;
      double th = 0;
      if (!HitAngleT(cal_.planes[p], pb.x(), pb.y(), pb.z(), &th)) continue;
      const double r = WrapPi(obs[i].theta[p] - th) * inv_sigma;
      const Eigen::RowVector3d g = HitAngleGradient(cal_.planes[p], pb) * inv_sigma;
      const Eigen::RowVector3d gC = g * C.transpose();  // d theta / d L
      Row row;
      row.rx = k;
      row.r = r;
      row.j = gC;
      row.h.head<3>() = -gC;
      row.h.tail<3>() = gC * so3::Hat(y);
      if (!std::isfinite(r) || !row.h.allFinite()) continue;
      row.outlier = std::fabs(r) > opt_.outlier_sigma;
      row.probe = probe;
      rows_.push_back(row);
    }
  }
  // Enough receivers with inlier hits for the pose projection to leave some.
  int receivers = 0;
  for (size_t a = 0; a < rows_.size(); ++a) {
    if (rows_[a].outlier || rows_[a].probe) continue;
    bool first = true;
    for (size_t b = 0; b < a && first; ++b) first = rows_[b].outlier || rows_[b].probe || rows_[b].rx != rows_[a].rx;
    receivers += first;
  }
  if (receivers < opt_.min_receivers) return;
  Mat6 N = Mat6::Zero();
  Eigen::Matrix<double, 6, 1> g6 = Eigen::Matrix<double, 6, 1>::Zero();
  for (const auto& row : rows_) {
    if (row.outlier || row.probe) continue;
    N += row.h.transpose() * row.h;
    g6 += row.h.transpose() * row.r;
  }
  Eigen::LDLT<Mat6> ldlt(N);
  if (ldlt.info() != Eigen::Success || !(ldlt.rcond() > 1e-12)) return;
  const Eigen::Matrix<double, 6, 1> dpose = ldlt.solve(g6);
  // Per receiver: b = J^T r~, A = J^T J - M^T N^-1 M with M = H^T J over its
  // inlier rows (A_all, b_all: every row, the same projection).
  touched_.clear();
  for (const auto& row : rows_) {
    Receiver& x = rx_[row.rx];
    if (row.probe) {
      // At the pose of the others: E[r~] = j delta, variance 1 + h N^-1 h^T.
      if (row.outlier) continue;
      const double rt = row.r - row.h.dot(dpose);
      const double wgt = 1.0 / (1.0 + row.h.dot(ldlt.solve(row.h.transpose())));
      x.mA += wgt * row.j.transpose() * row.j;
      x.mb += wgt * row.j.transpose() * rt;
      ++x.mhits;
      continue;
    }
    if (!x.touched) {
      x.touched = true;
      x.M.setZero();
      touched_.push_back(row.rx);
    }
    const double rt = row.r - row.h.dot(dpose);
    const Mat3 jj = row.j.transpose() * row.j;
    const Vec3 jr = row.j.transpose() * rt;
    x.current.A_all += jj;
    x.current.b_all += jr;
    if (row.outlier) {
      ++x.current.outliers;
      continue;
    }
    ++x.current.hits;
    x.current.A += jj;
    x.current.b += jr;
    x.M += row.h.transpose() * row.j;
  }
  for (int k : touched_) {
    Receiver& x = rx_[k];
    x.touched = false;
    const Mat3 S = x.M.transpose() * ldlt.solve(x.M);
    x.current.A -= S;
    x.current.A_all -= S;
  }
  ++revolutions_used_;
}

}  // namespace lps
