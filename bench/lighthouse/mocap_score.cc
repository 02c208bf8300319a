#include "mocap_score.h"

#include <ceres/ceres.h>
#include <ceres/manifold.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SVD>

#ifdef LPS_MOCAP_SCORE_HAVE_CAIRO
#include <cairo.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

namespace lps::bench {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

bool ScoreOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(search_ms >= 0 && search_ms <= 1e6)) return fail("search_ms must be in [0, 1e6]");
  if (!(max_lever_m >= 0 && std::isfinite(max_lever_m))) return fail("max_lever_m must be >= 0");
  if (!(max_interp_gap_ms > 0 && std::isfinite(max_interp_gap_ms))) return fail("max_interp_gap_ms must be > 0");
  if (!(mocap_sigma_m >= 0 && std::isfinite(mocap_sigma_m))) return fail("mocap_sigma_m must be >= 0");
  if (!(static_speed_m_s > 0)) return fail("static_speed_m_s must be > 0");
  if (!(static_min_s > 0)) return fail("static_min_s must be > 0");
  if (!(speed_window_s > 0 && std::isfinite(speed_window_s))) return fail("speed_window_s must be > 0");
  if (!(mocap_glitch_m >= 0)) return fail("mocap_glitch_m must be >= 0 (0 keeps every frame)");
  if (!(max_clock_rate_error > 0 && max_clock_rate_error < 1)) return fail("max_clock_rate_error must be in (0, 1)");
  if (!(outlier_sigmas > 0)) return fail("outlier_sigmas must be > 0");
  if (max_num_iterations < 1) return fail("max_num_iterations must be >= 1");
  if (refits < 1) return fail("refits must be >= 1");
  return true;
}

std::vector<MocapSample> DropMissing(const std::vector<MocapSample>& mocap) {
  std::vector<MocapSample> out;
  out.reserve(mocap.size());
  for (const auto& m : mocap)
    if (std::isfinite(m.t_ms) && m.p.allFinite()) out.push_back(m);
  return out;
}

bool MocapFromArray(const std::vector<double>& data, int rows, int cols, int t_col, int x_col, double t_to_ms,
                    double p_to_m, std::vector<MocapSample>* out, std::string* error) {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  if (!out) return fail("MocapFromArray needs an output vector");
  out->clear();
  if (rows < 0 || cols < 0 || data.size() != static_cast<size_t>(rows) * static_cast<size_t>(cols))
    return fail("array of " + std::to_string(data.size()) + " values is not " + std::to_string(rows) + " x " +
                std::to_string(cols));
  if (t_col < 0 || t_col >= cols) return fail("time column " + std::to_string(t_col) + " is outside the " +
                                              std::to_string(cols) + " columns");
  if (x_col < 0 || x_col + 2 >= cols)
    return fail("position columns " + std::to_string(x_col) + ".." + std::to_string(x_col + 2) + " are outside the " +
                std::to_string(cols) + " columns");
  for (int r = 0; r < rows; ++r) {
    const double* row = data.data() + static_cast<size_t>(r) * cols;
    MocapSample s;
    s.t_ms = row[t_col] * t_to_ms;
    s.p = Vec3(row[x_col], row[x_col + 1], row[x_col + 2]) * p_to_m;
    if (std::isfinite(s.t_ms) && s.p.allFinite()) out->push_back(s);
  }
  return true;
}

namespace {

constexpr int kMinPairs = 10;        // poses with mocap needed for an alignment
constexpr double kChi2_3_999 = 16.266;

std::string Fmt(const char* f, double a) {
  char b[64];
  std::snprintf(b, sizeof b, f, a);
  return b;
}

// Motion capture frames sorted by time, with the segments between
// consecutive frames that may be interpolated (no more than max_gap apart).
class Track {
 public:
  std::vector<double> T;      // ms
  std::vector<Vec3> P;        // m
  std::vector<Vec3> slope;    // per segment k (T[k] .. T[k+1]), m/ms
  std::vector<char> usable;   // per segment: interpolation allowed
  std::vector<int> bad_before;  // bad_before[k]: unusable segments among 0..k-1

  void Build(std::vector<MocapSample> frames, double max_gap_ms) {
    std::stable_sort(frames.begin(), frames.end(),
                     [](const MocapSample& x, const MocapSample& y) { return x.t_ms < y.t_ms; });
    T.clear();
    P.clear();
    for (const auto& f : frames) {
      if (!T.empty() && f.t_ms == T.back()) continue;  // duplicate time: keep the first
      T.push_back(f.t_ms);
      P.push_back(f.p);
    }
    const size_t n = T.size();
    slope.assign(n > 0 ? n - 1 : 0, Vec3::Zero());
    usable.assign(slope.size(), 0);
    bad_before.assign(slope.size() + 1, 0);
    for (size_t k = 0; k + 1 < n; ++k) {
      const double dt = T[k + 1] - T[k];
      usable[k] = dt > 0 && dt <= max_gap_ms;
      slope[k] = (P[k + 1] - P[k]) / dt;
      bad_before[k + 1] = bad_before[k] + (usable[k] ? 0 : 1);
    }
  }
  int Segments() const { return static_cast<int>(usable.size()); }

  // The segment with T[k] <= t <= T[k+1]; -1 outside the recording.
  int Find(double t) const {
    if (T.size() < 2 || !(t >= T.front()) || !(t <= T.back())) return -1;
    const auto k = static_cast<int>(std::upper_bound(T.begin(), T.end(), t) - T.begin());
    return std::min(k, Segments()) - 1;
  }
  // Interpolated position at t; false outside the recording or in a gap.
  bool At(double t, Vec3* p, int* seg = nullptr) const {
    const int k = Find(t);
    if (k < 0 || !usable[k]) return false;
    *p = P[k] + (t - T[k]) * slope[k];
    if (seg) *seg = k;
    return true;
  }
  // Whether every segment from the one holding t0 to the one holding t1 may
  // be interpolated (t0 <= t1).
  bool Contiguous(double t0, double t1) const {
    const int a = Find(t0), b = Find(t1);
    if (a < 0 || b < 0) return false;
    return bad_before[b + 1] - bad_before[a] == 0;
  }
  // The velocity over the five segments around segment k (frames k-2 ..
  // k+3), which do not depend on one frame much; false near a gap or an end.
  bool Wide(int k, Vec3* v) const {
    if (k < 2 || k + 3 >= static_cast<int>(T.size())) return false;
    if (bad_before[k + 3] - bad_before[k - 2] != 0) return false;
    *v = (P[k + 3] - P[k - 2]) / (T[k + 3] - T[k - 2]);
    return true;
  }
};

// Drops single-frame glitches: a frame farther than `limit` from the line
// between its neighbours (both within max_gap) whose deviation is a local
// maximum; repeated until none is left. Returns the number dropped.
int64_t DropGlitches(std::vector<MocapSample>* frames, double limit, double max_gap_ms) {
  if (!(limit > 0)) return 0;
  std::stable_sort(frames->begin(), frames->end(),
                   [](const MocapSample& x, const MocapSample& y) { return x.t_ms < y.t_ms; });
  int64_t dropped = 0;
  std::vector<double> dev;
  std::vector<char> drop;
  for (int pass = 0; pass < 1000; ++pass) {
    auto& f = *frames;
    const size_t n = f.size();
    if (n < 3) break;
    dev.assign(n, 0.0);
    for (size_t k = 1; k + 1 < n; ++k) {
      const double d0 = f[k].t_ms - f[k - 1].t_ms, d1 = f[k + 1].t_ms - f[k].t_ms;
      if (!(d0 > 0 && d1 > 0 && d0 <= max_gap_ms && d1 <= max_gap_ms)) continue;
      const Vec3 line = f[k - 1].p + (f[k + 1].p - f[k - 1].p) * (d0 / (d0 + d1));
      dev[k] = (f[k].p - line).norm();
    }
    drop.assign(n, 0);
    bool any = false;
    for (size_t k = 1; k + 1 < n; ++k) {
      // Largest of its neighbourhood (ties: the later one), so that the
      // frames next to a glitch, pulled by it, stay.
      if (dev[k] > limit && dev[k] > dev[k - 1] && dev[k] >= dev[k + 1]) drop[k] = any = true;
    }
    if (!any) break;
    size_t w = 0;
    for (size_t k = 0; k < n; ++k) {
      if (drop[k]) {
        ++dropped;
        continue;
      }
      f[w++] = f[k];
    }
    f.resize(w);
  }
  return dropped;
}

// A pose prepared for the fit: time relative to the clock reference, position,
// orientation (identity when the lever is not fitted), covariance.
struct Pose {
  int index;
  double dt_ms;  // log time minus the reference, ms
  Vec3 p;
  Mat3 C;
  Mat3 cov;
  bool has_cov;
};

// Closed-form rigid alignment (no scale) from accumulated sums, for the grid
// search: the least-squares R, t with n_i ~ R b_i + t and the RMS at them.
struct RigidSums {
  Vec3 b0, n0;  // reference points subtracted before summing (conditioning)
  double count = 0, sbb = 0, snn = 0;
  Vec3 sb = Vec3::Zero(), sn = Vec3::Zero();
  Mat3 H = Mat3::Zero();  // sum of n b^T

  void Add(const Vec3& b_in, const Vec3& n_in) {
    const Vec3 b = b_in - b0, n = n_in - n0;
    count += 1;
    sb += b;
    sn += n;
    sbb += b.squaredNorm();
    snn += n.squaredNorm();
    H += n * b.transpose();
  }
  bool Solve(Mat3* R, Vec3* t, double* rms) const {
    if (count < 3) return false;
    const Vec3 cb = sb / count, cn = sn / count;
    const Mat3 Hc = H - count * cn * cb.transpose();
    Eigen::JacobiSVD<Mat3> svd(Hc, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Vec3 s = svd.singularValues();
    if (!(s(1) > 1e-12 * std::max(1.0, s(0)))) return false;  // collinear
    Mat3 D = Mat3::Identity();
    D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
    *R = svd.matrixU() * D * svd.matrixV().transpose();
    *t = (cn + n0) - *R * (cb + b0);
    const double cost = (snn - count * cn.squaredNorm()) + (sbb - count * cb.squaredNorm()) -
                        2 * (s(0) + s(1) + D(2, 2) * s(2));
    *rms = std::sqrt(std::max(0.0, cost) / count);
    return true;
  }
};

// Residual of one pose: mocap at the mapped time, from the segment `seg`
// (linear in time, continued beyond it), minus the predicted marker
// centroid: m(a + s dt) - (R (p + C lever) + t). Each fit keeps every pose's
// segment fixed, so the residual is smooth in the clock parameters and a
// pose cannot slide onto frames the selection did not check; the next round
// re-selects the segments at the new clock.
struct PoseResidual {
  const Track* track;
  int seg;
  double dt_ms;
  Vec3 p;
  Mat3 C;

  template <typename T>
  bool operator()(const T* a, const T* s, const T* q, const T* tr, const T* lever, const T* scale, T* r) const {
    const T tau = a[0] + s[0] * dt_ms;
    const int k = seg;
    const Eigen::Map<const Eigen::Quaternion<T>> Q(q);
    const Eigen::Matrix<T, 3, 1> l(lever[0], lever[1], lever[2]);
    const Eigen::Matrix<T, 3, 1> body = p.cast<T>() + C.cast<T>() * l;
    const Eigen::Matrix<T, 3, 1> pred = scale[0] * (Q * body) + Eigen::Matrix<T, 3, 1>(tr[0], tr[1], tr[2]);
    const T since = tau - track->T[k];
    for (int i = 0; i < 3; ++i) r[i] = track->P[k][i] + since * track->slope[k][i] - pred[i];
    return true;
  }
};

// The fitted parameters, in the storage Ceres works on.
struct Params {
  double a = 0;            // mocap time at the reference log time, ms
  double s = 1;            // clock scale
  double q[4] = {0, 0, 0, 1};  // R as an Eigen quaternion (x, y, z, w)
  double t[3] = {0, 0, 0};
  double lever[3] = {0, 0, 0};
  double k = 1;            // spatial scale (1 unless ScoreOptions::fit_space_scale)

  Mat3 R() const { return Eigen::Quaterniond(q[3], q[0], q[1], q[2]).normalized().toRotationMatrix(); }
  Vec3 T() const { return Vec3(t[0], t[1], t[2]); }
  Vec3 L() const { return Vec3(lever[0], lever[1], lever[2]); }
  void SetR(const Mat3& R) {
    Eigen::Quaterniond e(R);
    e.normalize();
    q[0] = e.x(), q[1] = e.y(), q[2] = e.z(), q[3] = e.w();
  }
};

// Median of |x| (destroys the order of x).
double MedianAbs(std::vector<double>* x) {
  if (x->empty()) return 0;
  for (double& v : *x) v = std::fabs(v);
  auto mid = x->begin() + static_cast<std::ptrdiff_t>(x->size() / 2);
  std::nth_element(x->begin(), mid, x->end());
  return *mid;
}

ScoreResult Score(const std::vector<EstimatedPose>& est, const std::vector<MocapSample>& mocap_in,
                  int64_t marker_on_us, int64_t marker_off_us, const ScoreOptions& o, bool with_orientation) {
  ScoreResult res;
  auto fail = [&](const std::string& m) {
    res.ok = false;
    res.message = m;
    return res;
  };
  std::string why;
  if (!o.IsValid(&why)) return fail("invalid ScoreOptions: " + why);
  if (est.empty()) return fail("no estimated poses");
  if (mocap_in.empty()) return fail("no motion capture samples");

  // OK poses with finite values, sorted by time.
  std::vector<int> order;
  for (int i = 0; i < static_cast<int>(est.size()); ++i) {
    const auto& e = est[i];
    if (!e.ok || !e.p.allFinite()) continue;
    if (with_orientation && !e.C.allFinite()) continue;
    order.push_back(i);
  }
  if (order.empty())
    return fail("no OK estimated poses (" + std::to_string(est.size()) + " poses, none OK with a finite position)");
  std::stable_sort(order.begin(), order.end(), [&](int x, int y) { return est[x].t_us < est[y].t_us; });

  std::vector<MocapSample> frames = DropMissing(mocap_in);
  if (frames.empty())
    return fail("motion capture has no frames with markers seen (all " + std::to_string(mocap_in.size()) +
                " samples are NaN)");
  if (marker_off_us <= marker_on_us)
    return fail("LED events: marker off (" + std::to_string(marker_off_us) + " us) is not after marker on (" +
                std::to_string(marker_on_us) + " us)");
  const int64_t first_us = est[order.front()].t_us, last_us = est[order.back()].t_us;
  const bool any_inside = std::any_of(order.begin(), order.end(), [&](int i) {
    return est[i].t_us >= marker_on_us && est[i].t_us <= marker_off_us;
  });
  if (!any_inside)
    return fail("no OK pose between the LED events (markers on at " + std::to_string(marker_on_us) + " us, off at " +
                std::to_string(marker_off_us) + " us; the OK poses span " + std::to_string(first_us) + " .. " +
                std::to_string(last_us) + " us): the events are not in this log's range");

  // Initial clock map: marker on -> the first frame with markers seen, marker
  // off -> the last. The frames before glitch removal set it (a glitch is a
  // frame with markers seen).
  double t_first = frames.front().t_ms, t_last = frames.front().t_ms;
  for (const auto& f : frames) t_first = std::min(t_first, f.t_ms), t_last = std::max(t_last, f.t_ms);
  const double log_span_ms = static_cast<double>(marker_off_us - marker_on_us) / 1000.0;
  const double s0 = (t_last - t_first) / log_span_ms;
  if (!(std::fabs(s0 - 1) <= o.max_clock_rate_error))
    return fail("the LED events span " + Fmt("%.1f", log_span_ms) + " ms of log time but the motion capture frames " +
                "with markers seen span " + Fmt("%.1f", t_last - t_first) + " ms (clock rate " + Fmt("%.5f", s0) +
                "): the events do not belong to this motion capture recording");

  res.n_mocap_glitches = DropGlitches(&frames, o.mocap_glitch_m, o.max_interp_gap_ms);
  Track track;
  track.Build(std::move(frames), o.max_interp_gap_ms);
  res.n_mocap_frames = static_cast<int64_t>(track.T.size());
  if (track.T.size() < 2 || std::none_of(track.usable.begin(), track.usable.end(), [](char u) { return u != 0; }))
    return fail("motion capture has no two frames within max_interp_gap_ms (" + Fmt("%g", o.max_interp_gap_ms) +
                " ms) to interpolate between");

  // The clock is parametrised about the middle of the LED interval: t_mocap =
  // a + s (t_log - ref), which keeps a and s nearly uncorrelated.
  const int64_t ref_us = marker_on_us + (marker_off_us - marker_on_us) / 2;
  const double ref_ms = static_cast<double>(ref_us) / 1000.0;
  std::vector<Pose> poses;
  poses.reserve(order.size());
  for (int i : order) {
    const auto& e = est[i];
    Pose p;
    p.index = i;
    p.dt_ms = static_cast<double>(e.t_us - ref_us) / 1000.0;
    p.p = e.p;
    p.C = with_orientation ? e.C : Mat3::Identity();
    p.cov = e.cov_p;
    p.has_cov = e.cov_p.allFinite() && !e.cov_p.isZero(0);
    poses.push_back(p);
  }

  // Grid search over the offset (1 ms steps) at the LED rate. At each
  // offset: the rigid alignment in closed form, alternated with the lever
  // arm's least-squares value for that alignment (the lever matters here:
  // when the body turns with its path, an unmodelled lever looks like a
  // time shift of tens of milliseconds).
  const bool fit_lever = with_orientation && o.max_lever_m > 0;
  const double a0 = t_first + s0 * static_cast<double>(ref_us - marker_on_us) / 1000.0;
  const int steps = static_cast<int>(std::floor(o.search_ms));
  Params par;
  par.s = s0;
  double best_rms = std::numeric_limits<double>::infinity();
  Vec3 m;
  std::vector<std::pair<int, Vec3>> pairs;
  // Every stride-th pose is enough for a 1 ms grid (about 3000 poses).
  const int stride = std::max<int>(1, static_cast<int>(poses.size() / 3000));
  for (int k = -steps; k <= steps; ++k) {
    const double a = a0 + k;
    pairs.clear();
    for (int i = 0; i < static_cast<int>(poses.size()); i += stride)
      if (track.At(a + s0 * poses[i].dt_ms, &m)) pairs.emplace_back(i, m);
    if (static_cast<int>(pairs.size()) < kMinPairs) continue;
    Vec3 lever = Vec3::Zero(), t;
    Mat3 R;
    double rms = 0;
    bool solved = true;
    for (int pass = 0; pass < (fit_lever ? 20 : 1); ++pass) {
      if (pass > 0) {
        // Lever for this R, t: mean of C^T (R^T (m - t) - p) (C orthonormal), within the bounds.
        Vec3 sum = Vec3::Zero();
        for (const auto& [i, mi] : pairs) sum += poses[i].C.transpose() * (R.transpose() * (mi - t) - poses[i].p);
        const Vec3 next = (sum / static_cast<double>(pairs.size())).cwiseMax(-o.max_lever_m).cwiseMin(o.max_lever_m);
        const double change = (next - lever).norm();
        lever = next;
        if (change < 1e-5) break;
      }
      RigidSums sums;
      sums.b0 = poses[pairs.front().first].p;
      sums.n0 = pairs.front().second;
      for (const auto& [i, mi] : pairs) sums.Add(poses[i].p + poses[i].C * lever, mi);
      if (!sums.Solve(&R, &t, &rms)) {
        solved = false;
        break;
      }
    }
    if (solved && rms < best_rms) {
      best_rms = rms;
      par.a = a;
      par.SetR(R);
      for (int i = 0; i < 3; ++i) par.t[i] = t(i), par.lever[i] = lever(i);
    }
  }
  if (!std::isfinite(best_rms))
    return fail("no clock offset within +-" + Fmt("%g", o.search_ms) + " ms of the LED alignment gives " +
                std::to_string(kMinPairs) + " or more OK poses with motion capture and a non-collinear trajectory");

  // Robust joint fit. Each round selects the poses with mocap at the current
  // clock whose residual is within outlier_sigmas robust sigmas, then solves
  // with a Huber loss; it ends when the selection repeats.
  auto residual = [&](const Pose& p, int seg) {
    PoseResidual f{&track, seg, p.dt_ms, p.p, p.C};
    Vec3 r;
    f(&par.a, &par.s, par.q, par.t, par.lever, &par.k, r.data());
    return r;
  };
  std::vector<int> sel_prev, seg_prev;
  int64_t n_fit = 0;
  for (int round = 0; round < o.refits; ++round) {
    std::vector<int> sel, seg;
    std::vector<Vec3> r;
    for (int i = 0; i < static_cast<int>(poses.size()); ++i) {
      int k;
      if (!track.At(par.a + par.s * poses[i].dt_ms, &m, &k)) continue;
      sel.push_back(i);
      seg.push_back(k);
      r.push_back(residual(poses[i], k));
    }
    if (static_cast<int>(sel.size()) < kMinPairs)
      return fail("only " + std::to_string(sel.size()) + " OK poses fall within the motion capture after alignment");
    // Robust per-axis sigma of the residuals (normalised median absolute value).
    std::vector<double> comp;
    comp.reserve(3 * r.size());
    for (const auto& v : r) comp.insert(comp.end(), {v(0), v(1), v(2)});
    const double sigma = std::max({1.4826 * MedianAbs(&comp), o.mocap_sigma_m, 1e-6});
    // Left out of the fit: outliers; every pose interpolated from a frame an
    // outlier was interpolated from; and every pose whose segment's slope
    // departs from the velocity over the frames around it by more than the
    // outlier limit per frame period. Near a mocap glitch the slope is huge,
    // so such a pose, even with a small residual, would pull the clock by up
    // to a frame period with a weight of thousands of ordinary poses.
    const double limit = o.outlier_sigmas * sigma;
    std::vector<char> suspect(track.T.size(), 0);
    for (size_t j = 0; j < sel.size(); ++j)
      if (r[j].norm() > limit) suspect[seg[j]] = suspect[seg[j] + 1] = 1;
    size_t w = 0;
    Vec3 wide;
    for (size_t j = 0; j < sel.size(); ++j) {
      const int k = seg[j];
      if (r[j].norm() > limit || suspect[k] || suspect[k + 1]) continue;
      if (track.Wide(k, &wide) && (track.slope[k] - wide).norm() * (track.T[k + 1] - track.T[k]) > limit) continue;
      sel[w] = sel[j];
      seg[w] = seg[j];
      ++w;
    }
    sel.resize(w);
    seg.resize(w);
    if (static_cast<int>(sel.size()) < kMinPairs)
      return fail("only " + std::to_string(sel.size()) + " poses are inliers of the alignment");
    if (sel == sel_prev && seg == seg_prev) break;  // the same poses and segments as the last fit: converged
    sel_prev = sel;
    seg_prev = seg;
    n_fit = static_cast<int64_t>(sel.size());

    ceres::Problem::Options po;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(po);
    ceres::HuberLoss loss(3 * std::sqrt(3.0) * sigma);  // 3 sigmas of the residual norm
    ceres::EigenQuaternionManifold quaternion;
    problem.AddParameterBlock(&par.a, 1);
    problem.AddParameterBlock(&par.s, 1);
    problem.AddParameterBlock(par.q, 4, &quaternion);
    problem.AddParameterBlock(par.t, 3);
    problem.AddParameterBlock(par.lever, 3);
    problem.AddParameterBlock(&par.k, 1);
    if (!o.fit_space_scale) problem.SetParameterBlockConstant(&par.k);
    for (size_t j = 0; j < sel.size(); ++j) {
      const Pose& p = poses[sel[j]];
      auto* cost = new ceres::AutoDiffCostFunction<PoseResidual, 3, 1, 1, 4, 3, 3, 1>(
          new PoseResidual{&track, seg[j], p.dt_ms, p.p, p.C});
      problem.AddResidualBlock(cost, &loss, &par.a, &par.s, par.q, par.t, par.lever, &par.k);
    }
    if (fit_lever) {
      for (int i = 0; i < 3; ++i) {
        problem.SetParameterLowerBound(par.lever, i, -o.max_lever_m);
        problem.SetParameterUpperBound(par.lever, i, o.max_lever_m);
      }
    } else {
      problem.SetParameterBlockConstant(par.lever);
    }
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_QR;
    so.logging_type = ceres::SILENT;
    so.minimizer_progress_to_stdout = false;
    so.max_num_iterations = o.max_num_iterations;
    so.function_tolerance = 1e-14;
    so.gradient_tolerance = 1e-14;
    so.parameter_tolerance = 1e-12;
    so.num_threads = 1;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    if (!summary.IsSolutionUsable()) return fail("the alignment fit failed: " + summary.message);
  }
  // Normalise the quaternion's storage (the manifold keeps it unit; this
  // removes rounding).
  par.SetR(par.R());

  res.scale = par.s;
  res.offset_ms = par.a - par.s * ref_ms;
  res.R = par.R();
  res.t = par.T();
  res.lever = par.L();
  res.space_scale = par.k;
  res.n_fit = n_fit;
  if (fit_lever)
    for (int i = 0; i < 3; ++i) res.lever_at_bound |= std::fabs(par.lever[i]) >= o.max_lever_m * (1 - 1e-6);

  // Scoring: every OK pose with mocap under the interpolation rule.
  std::vector<double> errs;
  double nees_sum = 0;
  int64_t nees_n = 0, nees_out = 0;
  double t0 = 0;
  for (const auto& p : poses) {
    const double tau = par.a + par.s * p.dt_ms;
    int k;
    if (!track.At(tau, &m, &k)) continue;
    const Vec3 e = residual(p, k);
    const double err_mm = e.norm() * 1e3;
    // Interpolation between two frames with independent errors: variance
    // sigma^2 (w^2 + (1 - w)^2) per axis.
    const double wk = (tau - track.T[k]) / (track.T[k + 1] - track.T[k]);
    const double mocap_var = o.mocap_sigma_m * o.mocap_sigma_m * (wk * wk + (1 - wk) * (1 - wk));
    if (res.t_s.empty()) t0 = tau;
    res.t_s.push_back((tau - t0) / 1000.0);
    res.err_mm.push_back(err_mm);
    res.err_m.push_back(e);
    res.pose_index.push_back(p.index);
    errs.push_back(err_mm);
    double sigma3 = 0;
    if (p.has_cov) {
      const Mat3 S = res.R * p.cov * res.R.transpose() + mocap_var * Mat3::Identity();
      Eigen::SelfAdjointEigenSolver<Mat3> eig(S, Eigen::EigenvaluesOnly);
      const Vec3 ev = eig.eigenvalues();
      if (eig.info() == Eigen::Success && ev(0) > 0) {
        sigma3 = 3e3 * std::sqrt(ev(2));
        if (with_orientation) {
          const double nees = e.dot(S.ldlt().solve(e));
          nees_sum += nees;
          ++nees_n;
          nees_out += nees > kChi2_3_999;
        }
      }
    }
    res.sigma3_mm.push_back(sigma3);
  }
  res.n_scored = static_cast<int64_t>(errs.size());
  if (errs.empty()) return fail("no OK pose has motion capture within the interpolation rule after alignment");
  double sum = 0, sum2 = 0;
  for (double e : errs) sum += e, sum2 += e * e;
  res.mean_mm = sum / static_cast<double>(errs.size());
  res.rms_mm = std::sqrt(sum2 / static_cast<double>(errs.size()));
  std::sort(errs.begin(), errs.end());
  const size_t rank95 = static_cast<size_t>(std::ceil(0.95 * static_cast<double>(errs.size())));
  res.p95_mm = errs[std::max<size_t>(rank95, 1) - 1];
  res.max_mm = errs.back();
  if (nees_n > 0) {
    res.nees_mean = nees_sum / static_cast<double>(nees_n);
    res.nees_outside_999 = static_cast<double>(nees_out) / static_cast<double>(nees_n);
  }

  // Jitter: static windows are runs of mocap frames whose speed stays below
  // static_speed_m_s, without a gap, lasting static_min_s or more. The speed
  // at a frame is the least-squares slope of the frames within
  // +-speed_window_s / 2 (a smoothed velocity: a central difference of two
  // frames would let mocap noise cross a 1 cm/s threshold every few hundred
  // frames at 0.2 mm per axis).
  const double half = o.speed_window_s * 500.0;  // ms
  const size_t nf = track.T.size();
  std::vector<char> still(nf, 0);
  for (size_t k = 0, lo = 0, hi = 0; k < nf; ++k) {
    while (track.T[lo] < track.T[k] - half) ++lo;
    while (hi + 1 < nf && track.T[hi + 1] <= track.T[k] + half) ++hi;
    if (lo == 0 && track.T[k] - track.T[0] < half) continue;             // the window leaves the recording
    if (hi + 1 == nf && track.T[nf - 1] - track.T[k] < half) continue;
    if (hi - lo < 2 || !track.Contiguous(track.T[lo], track.T[hi])) continue;
    double st = 0, stt = 0;
    Vec3 sp = Vec3::Zero(), stp = Vec3::Zero();
    for (size_t j = lo; j <= hi; ++j) {
      const double tj = track.T[j] - track.T[k];
      st += tj, stt += tj * tj, sp += track.P[j], stp += tj * track.P[j];
    }
    const double cnt = static_cast<double>(hi - lo + 1), var = stt - st * st / cnt;
    if (!(var > 0)) continue;
    const Vec3 v = (stp - st * sp / cnt) / var;  // m/ms
    still[k] = 1e3 * v.norm() < o.static_speed_m_s;
  }
  std::vector<std::pair<int, int>> windows;  // first and last frame
  for (size_t k = 0; k < nf;) {
    if (!still[k]) {
      ++k;
      continue;
    }
    size_t j = k;
    while (j + 1 < nf && still[j + 1] && track.usable[j]) ++j;
    if ((track.T[j] - track.T[k]) / 1000.0 >= o.static_min_s) windows.emplace_back(static_cast<int>(k), static_cast<int>(j));
    k = j + 1;
  }
  res.n_static_windows = static_cast<int>(windows.size());
  if (!windows.empty()) {
    double mocap_sum = 0;
    int64_t mocap_n = 0;
    for (const auto& [k0, k1] : windows) {
      res.static_s += (track.T[k1] - track.T[k0]) / 1000.0;
      for (int k = k0; k < k1; ++k) mocap_sum += (track.P[k + 1] - track.P[k]).squaredNorm(), ++mocap_n;
    }
    if (mocap_n > 0) res.mocap_jitter_mm = 1e3 * std::sqrt(mocap_sum / static_cast<double>(mocap_n));
    auto window_of = [&](double tau) {
      // The window whose span holds tau, or -1.
      auto it = std::upper_bound(windows.begin(), windows.end(), tau,
                                 [&](double x, const std::pair<int, int>& w) { return x < track.T[w.first]; });
      if (it == windows.begin()) return -1;
      --it;
      return tau <= track.T[it->second] ? static_cast<int>(it - windows.begin()) : -1;
    };
    double est_sum = 0;
    int64_t est_n = 0;
    for (size_t i = 0; i + 1 < poses.size(); ++i) {
      const int w0 = window_of(par.a + par.s * poses[i].dt_ms);
      if (w0 < 0 || w0 != window_of(par.a + par.s * poses[i + 1].dt_ms)) continue;
      est_sum += (res.R * (poses[i + 1].p - poses[i].p)).squaredNorm();
      ++est_n;
    }
    if (est_n > 0) res.jitter_mm = 1e3 * std::sqrt(est_sum / static_cast<double>(est_n));
  }

  res.ok = true;
  char buf[400];
  std::snprintf(buf, sizeof buf,
                "scored %lld of %zu OK poses: mean %.3f mm, RMS %.3f mm, p95 %.3f mm, max %.3f mm; "
                "offset %.3f ms, scale %.7f, lever (%.1f, %.1f, %.1f) mm",
                static_cast<long long>(res.n_scored), poses.size(), res.mean_mm, res.rms_mm, res.p95_mm, res.max_mm,
                res.offset_ms, res.scale, 1e3 * res.lever(0), 1e3 * res.lever(1), 1e3 * res.lever(2));
  res.message = buf;
  if (res.lever_at_bound)
    res.message += "; note: the lever arm is at its bound max_lever_m (" + Fmt("%g", o.max_lever_m) +
                   " m): it is longer than that or not observable from this motion";
  return res;
}

}  // namespace

ScoreResult ScoreTrajectory(const std::vector<EstimatedPose>& est, const std::vector<MocapSample>& mocap,
                            int64_t marker_on_us, int64_t marker_off_us, const ScoreOptions& o) {
  try {
    return Score(est, mocap, marker_on_us, marker_off_us, o, true);
  } catch (const std::exception& e) {
    ScoreResult r;
    r.message = std::string("scoring failed: ") + e.what();
    return r;
  }
}

ScoreResult ScorePositions(const std::vector<EstimatedPose>& est, const std::vector<MocapSample>& mocap,
                           int64_t marker_on_us, int64_t marker_off_us, const ScoreOptions& o) {
  try {
    return Score(est, mocap, marker_on_us, marker_off_us, o, false);
  } catch (const std::exception& e) {
    ScoreResult r;
    r.message = std::string("scoring failed: ") + e.what();
    return r;
  }
}

#ifdef LPS_MOCAP_SCORE_HAVE_CAIRO

bool PlotAvailable() { return true; }

bool PlotError(const ScoreResult& r, const std::string& title, const std::string& png_path, std::string* error) {
  auto fail = [&](const std::string& m) {
    if (error) *error = m;
    return false;
  };
  const size_t n = r.t_s.size();
  if (!r.ok || n == 0) return fail("nothing to plot (" + (r.ok ? std::string("no scored poses") : r.message) + ")");
  if (r.err_mm.size() != n || r.sigma3_mm.size() != n) return fail("t_s, err_mm and sigma3_mm differ in length");

  const int width = 1100, height = 560;
  const double t1 = std::max(r.t_s.back(), 1e-3);
  // y scale: the 99th percentile of the errors and the band, with headroom.
  std::vector<double> mags;
  mags.reserve(2 * n);
  for (size_t k = 0; k < n; ++k) mags.push_back(r.err_mm[k]), mags.push_back(r.sigma3_mm[k]);
  std::sort(mags.begin(), mags.end());
  double ymax = mags[static_cast<size_t>(0.99 * static_cast<double>(mags.size() - 1))] * 1.15;
  if (!(ymax > 0)) ymax = 1.0;

  cairo_surface_t* surf = cairo_image_surface_create(CAIRO_FORMAT_RGB24, width, height);
  cairo_t* cr = cairo_create(surf);
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  const double L = 80, R = width - 20.0, top = 62, bottom = height - 50.0;
  auto X = [&](double t) { return L + t / t1 * (R - L); };
  auto Y = [&](double mm) { return bottom - std::clamp(mm / ymax, 0.0, 1.0) * (bottom - top); };

  char buf[400];
  cairo_set_font_size(cr, 14);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_move_to(cr, L, 22);
  cairo_show_text(cr, title.c_str());
  if (r.nees_mean >= 0) {
    std::snprintf(buf, sizeof buf,
                  "%lld poses: mean %.2f mm, RMS %.2f, p95 %.2f, max %.2f; NEES %.2f (ideal 3), %.2f %% above 16.27; "
                  "clock offset %.2f ms, scale %.6f",
                  static_cast<long long>(r.n_scored), r.mean_mm, r.rms_mm, r.p95_mm, r.max_mm, r.nees_mean,
                  100 * r.nees_outside_999, r.offset_ms, r.scale);
  } else {
    std::snprintf(buf, sizeof buf, "%lld poses: mean %.2f mm, RMS %.2f, p95 %.2f, max %.2f; clock offset %.2f ms, scale %.6f",
                  static_cast<long long>(r.n_scored), r.mean_mm, r.rms_mm, r.p95_mm, r.max_mm, r.offset_ms, r.scale);
  }
  cairo_set_font_size(cr, 12);
  cairo_move_to(cr, L, 42);
  cairo_show_text(cr, buf);

  // Band: 0 .. 3 sigma between consecutive scored poses (not across gaps).
  cairo_set_source_rgba(cr, 0.95, 0.55, 0.1, 0.30);
  for (size_t k = 0; k + 1 < n; ++k) {
    if (r.sigma3_mm[k] <= 0 || r.sigma3_mm[k + 1] <= 0 || r.t_s[k + 1] - r.t_s[k] > 0.5) continue;
    cairo_move_to(cr, X(r.t_s[k]), Y(0));
    cairo_line_to(cr, X(r.t_s[k]), Y(r.sigma3_mm[k]));
    cairo_line_to(cr, X(r.t_s[k + 1]), Y(r.sigma3_mm[k + 1]));
    cairo_line_to(cr, X(r.t_s[k + 1]), Y(0));
    cairo_close_path(cr);
  }
  cairo_fill(cr);

  // Grid and labels.
  double step = 1;
  for (double c : {1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0}) {
    step = c;
    if (t1 / c <= 12) break;
  }
  cairo_set_line_width(cr, 1);
  cairo_set_source_rgb(cr, 0.85, 0.85, 0.85);
  for (double f : {0.25, 0.5, 0.75, 1.0}) {
    cairo_move_to(cr, L, Y(f * ymax));
    cairo_line_to(cr, R, Y(f * ymax));
  }
  for (double t = 0; t <= t1 + 1e-9; t += step) {
    cairo_move_to(cr, X(t), top);
    cairo_line_to(cr, X(t), bottom);
  }
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
  cairo_set_font_size(cr, 11);
  for (double f : {0.0, 0.25, 0.5, 0.75, 1.0}) {
    std::snprintf(buf, sizeof buf, "%.2f", f * ymax);
    cairo_move_to(cr, L - 46, Y(f * ymax) + 4);
    cairo_show_text(cr, buf);
  }
  for (double t = 0; t <= t1 + 1e-9; t += step) {
    std::snprintf(buf, sizeof buf, "%g", t);
    cairo_move_to(cr, X(t) - 6, bottom + 16);
    cairo_show_text(cr, buf);
  }

  // Errors: dots; beyond the top of the scale as red ticks at the top.
  int above = 0;
  for (size_t k = 0; k < n; ++k) {
    if (r.err_mm[k] > ymax) {
      ++above;
      cairo_set_source_rgb(cr, 0.84, 0.15, 0.16);
      cairo_rectangle(cr, X(r.t_s[k]) - 0.5, top, 1.0, 6);
      cairo_fill(cr);
      continue;
    }
    cairo_set_source_rgb(cr, 0.12, 0.47, 0.71);
    cairo_arc(cr, X(r.t_s[k]), Y(r.err_mm[k]), 1.3, 0, 2 * std::numbers::pi);
    cairo_fill(cr);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, L, top, R - L, bottom - top);
  cairo_stroke(cr);
  cairo_set_font_size(cr, 12);
  std::snprintf(buf, sizeof buf,
                "|error| (mm) against motion capture; band: 3 sqrt(largest eigenvalue of the covariance); "
                "%d above the scale (red ticks)",
                above);
  cairo_move_to(cr, L + 8, top + 16);
  cairo_show_text(cr, buf);
  cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
  cairo_move_to(cr, (L + R) / 2 - 110, bottom + 36);
  cairo_show_text(cr, "time since the first scored pose (s)");
  cairo_destroy(cr);
  const cairo_status_t st = cairo_surface_write_to_png(surf, png_path.c_str());
  cairo_surface_destroy(surf);
  if (st != CAIRO_STATUS_SUCCESS) return fail("cannot write " + png_path + ": " + cairo_status_to_string(st));
  return true;
}

#else  // built without Cairo

bool PlotAvailable() { return false; }

bool PlotError(const ScoreResult&, const std::string&, const std::string& png_path, std::string* error) {
  if (error) *error = "cannot write " + png_path + ": lps_mocap_score was built without Cairo (libcairo2-dev)";
  return false;
}

#endif

}  // namespace lps::bench
