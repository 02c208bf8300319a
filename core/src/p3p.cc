#include <lps/p3p.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>

namespace lps::p3p {

namespace {

// Polynomials as coefficient arrays, lowest degree first, fixed capacity 5.
struct Poly {
  double c[5] = {0, 0, 0, 0, 0};
  int deg = 0;
};
Poly Mul(const Poly& a, const Poly& b) {
  Poly r;
  r.deg = a.deg + b.deg;
  for (int i = 0; i <= a.deg; ++i)
    for (int j = 0; j <= b.deg; ++j) r.c[i + j] += a.c[i] * b.c[j];
  return r;
}
Poly Add(const Poly& a, const Poly& b, double sb = 1.0) {
  Poly r;
  r.deg = std::max(a.deg, b.deg);
  for (int i = 0; i <= r.deg; ++i) r.c[i] = (i <= a.deg ? a.c[i] : 0) + sb * (i <= b.deg ? b.c[i] : 0);
  return r;
}
double Eval(const double* c, int deg, double x) {
  double v = c[deg];
  for (int i = deg - 1; i >= 0; --i) v = v * x + c[i];
  return v;
}
double EvalD(const double* c, int deg, double x) {
  double v = deg * c[deg];
  for (int i = deg - 1; i >= 1; --i) v = v * x + i * c[i];
  return v;
}

template <int N>
int CompanionRoots(const double* c, double* roots) {
  Eigen::Matrix<double, N, N> M = Eigen::Matrix<double, N, N>::Zero();
  for (int i = 1; i < N; ++i) M(i, i - 1) = 1.0;
  for (int i = 0; i < N; ++i) M(i, N - 1) = -c[i] / c[N];
  Eigen::EigenSolver<Eigen::Matrix<double, N, N>> es(M, false);
  int n = 0;
  for (int i = 0; i < N; ++i) {
    const auto z = es.eigenvalues()[i];
    // Complex pairs are kept too (their real part, once per pair): the central
    // quartic only seeds the exact non-central system, whose real roots can
    // sit where the central one has a complex pair (near the double-root
    // configurations). Newton on the exact system decides.
    // Near a double root the exact pair straddles the central pair's real
    // part, so a pair seeds both re - |im| and re + |im|.
    if (std::fabs(z.imag()) <= 1e-9 * (1.0 + std::fabs(z.real()))) {
      roots[n++] = z.real();
    } else if (z.imag() > 0) {
      roots[n++] = z.real() - z.imag();
      roots[n++] = z.real() + z.imag();
    }
  }
  return n;
}

// Real roots of m^3 + a m^2 + b m + c; returns the largest.
double LargestCubicRoot(double a, double b, double c) {
  // m = t - a/3: t^3 + P t + Q = 0.
  const double a3 = a / 3.0;
  const double P = b - a * a3;
  const double Q = c - a3 * b + 2.0 * a3 * a3 * a3;
  double t;
  const double disc = 0.25 * Q * Q + P * P * P / 27.0;
  if (disc > 0) {
    const double sq = std::sqrt(disc);
    t = std::cbrt(-0.5 * Q + sq) + std::cbrt(-0.5 * Q - sq);
  } else {
    // Three real roots (P <= 0): the largest is the k = 0 trigonometric one.
    const double r = std::sqrt(-P / 3.0);
    const double arg = r > 0 ? std::clamp(-0.5 * Q / (r * r * r), -1.0, 1.0) : 0.0;
    t = 2.0 * r * std::cos(std::acos(arg) / 3.0);
  }
  double m = t - a3;
  for (int it = 0; it < 2; ++it) {  // polish (Cardano loses digits when |disc| is small)
    const double f = ((m + a) * m + b) * m + c;
    const double df = (3.0 * m + 2.0 * a) * m + b;
    if (df == 0) break;
    m -= f / df;
  }
  return m;
}

// Ferrari: x^4 + b x^3 + c x^2 + d x + e (monic), the same output as
// CompanionRoots<4> (real roots, and re -+ |im| for each complex pair). False
// when the factorisation does not reproduce the quartic to working accuracy
// (near-biquadratic or badly scaled cases): the caller falls back.
bool FerrariRoots(double b, double c, double d, double e, double* roots, int* n) {
  const double b4 = 0.25 * b;
  const double b2 = b4 * b4;
  // x = y - b/4: y^4 + p y^2 + q y + r.
  const double p = c - 6.0 * b2;
  const double q = d - 2.0 * c * b4 + 8.0 * b2 * b4;
  const double r = e - d * b4 + c * b2 - 3.0 * b2 * b2;
  // Resolvent: m^3 + p m^2 + (p^2/4 - r) m - q^2/8 = 0, its largest root m >= 0.
  const double m = LargestCubicRoot(p, 0.25 * p * p - r, -0.125 * q * q);
  if (!(m > 0)) return false;
  const double s = std::sqrt(2.0 * m);
  const double h = 0.5 * p + m, g = 0.5 * q / s;
  const double c1 = h + g, c2 = h - g;  // (y^2 - s y + c1)(y^2 + s y + c2)
  const double scale = 1.0 + std::fabs(p) + std::fabs(q) + std::fabs(r);
  if (!(std::fabs(c1 * c2 - r) <= 1e-10 * scale)) return false;
  *n = 0;
  const double sh[2] = {0.5 * s, -0.5 * s}, cc[2] = {c1, c2};
  for (int k = 0; k < 2; ++k) {
    // y^2 - 2 sh y + cc = 0: y = sh +- sqrt(sh^2 - cc).
    const double disc = sh[k] * sh[k] - cc[k];
    const double tol = 1e-18 * (1.0 + sh[k] * sh[k] + std::fabs(cc[k]));
    if (disc >= -tol) {
      const double sq = std::sqrt(std::max(disc, 0.0));
      // Stable pair: the larger-magnitude root directly, the other by Vieta.
      const double y1 = sh[k] + (sh[k] >= 0 ? sq : -sq);
      const double y2 = y1 != 0 ? cc[k] / y1 : 0.0;
      roots[(*n)++] = y1 - b4;
      roots[(*n)++] = y2 - b4;
    } else {
      const double im = std::sqrt(-disc);
      roots[(*n)++] = sh[k] - b4 - im;
      roots[(*n)++] = sh[k] - b4 + im;
    }
  }
  return true;
}

}  // namespace

int RealRoots(const double* c, int deg, double* roots) {
  // Drop negligible leading coefficients.
  double scale = 0;
  for (int i = 0; i <= deg; ++i) scale = std::max(scale, std::fabs(c[i]));
  if (scale == 0) return 0;
  while (deg > 0 && std::fabs(c[deg]) <= 1e-14 * scale) --deg;
  int n = 0;
  switch (deg) {
    case 0: return 0;
    case 1: roots[0] = -c[0] / c[1]; return 1;
    case 2: n = CompanionRoots<2>(c, roots); break;
    case 3: n = CompanionRoots<3>(c, roots); break;
    case 4:
      if (!FerrariRoots(c[3] / c[4], c[2] / c[4], c[1] / c[4], c[0] / c[4], roots, &n))
        n = CompanionRoots<4>(c, roots);
      break;
    default: return 0;
  }
  // Polish the real roots with Newton on the polynomial itself.
  for (int k = 0; k < n; ++k) {
    if (std::fabs(Eval(c, deg, roots[k])) > 1e-6 * scale) continue;  // a complex pair's seed
    for (int it = 0; it < 3; ++it) {
      const double d = EvalD(c, deg, roots[k]);
      if (d == 0) break;
      roots[k] -= Eval(c, deg, roots[k]) / d;
    }
  }
  return n;
}

int SolveRanges(const Line L[3], const Vec3 X[3], Ranges out[4], int* unconverged) {
  *unconverged = 0;
  const double D12 = (X[0] - X[1]).squaredNorm();
  const double D13 = (X[0] - X[2]).squaredNorm();
  const double D23 = (X[1] - X[2]).squaredNorm();
  const double c12 = L[0].f.dot(L[1].f), c13 = L[0].f.dot(L[2].f), c23 = L[1].f.dot(L[2].f);
  const double K1 = D13 / D12, K2 = D23 / D12, dK = K1 - K2;
  // v = N(u) / M(u) from the difference of the two conics, then substitute
  // into (1 + v^2 - 2 v c13) = K1 (1 + u^2 - 2 u c12).
  Poly N;
  N.deg = 2;
  N.c[0] = 1.0 - dK;
  N.c[1] = 2.0 * dK * c12;
  N.c[2] = -1.0 - dK;
  Poly M;
  M.deg = 1;
  M.c[0] = 2.0 * c13;
  M.c[1] = -2.0 * c23;
  Poly R;
  R.deg = 2;
  R.c[0] = 1.0 - K1;
  R.c[1] = 2.0 * K1 * c12;
  R.c[2] = -K1;
  Poly m2c = M;
  for (auto& x : m2c.c) x *= -2.0 * c13;
  const Poly Q = Add(Add(Mul(N, N), Mul(N, m2c)), Mul(R, Mul(M, M)));
  double roots[8];
  const int nr = RealRoots(Q.c, Q.deg, roots);

  int n = 0;
  for (int k = 0; k < nr; ++k) {
    const double u = roots[k];
    const double m = Eval(M.c, 1, u);
    if (std::fabs(m) < 1e-12) {
      ++*unconverged;
      continue;
    }
    const double v = Eval(N.c, 2, u) / m;
    const double den = 1.0 + u * u - 2.0 * u * c12;
    if (!(u > 0 && v > 0 && den > 0)) continue;
    const double s1 = std::sqrt(D12 / den);
    Eigen::Vector3d l(s1, u * s1, v * s1);
    // Newton on the exact non-central system.
    bool ok = false;
    double prev_step = 1e300;
    for (int it = 0; it < 12; ++it) {
      Vec3 P[3];
      for (int i = 0; i < 3; ++i) P[i] = L[i].p + l[i] * L[i].f;
      const Vec3 d01 = P[0] - P[1], d02 = P[0] - P[2], d12 = P[1] - P[2];
      Eigen::Vector3d g(d01.squaredNorm() - D12, d02.squaredNorm() - D13, d12.squaredNorm() - D23);
      // J = [[a, -b, 0], [c, 0, -e], [0, f, -h]] (half of it: the factor 2
      // cancels with g's), solved by Cramer's rule.
      const double a = d01.dot(L[0].f), b = d01.dot(L[1].f), c = d02.dot(L[0].f), e = d02.dot(L[2].f),
                   f = d12.dot(L[1].f), h = d12.dot(L[2].f);
      const double det = a * e * f - b * c * h;
      if (!(std::fabs(det) > 1e-300)) break;
      const Eigen::Vector3d gh = 0.5 * g;
      // Inverse of [[a,-b,0],[c,0,-e],[0,f,-h]] times gh, by its adjugate.
      const double idet = 1.0 / det;
      const Eigen::Vector3d step(((e * f) * gh[0] + (-b * h) * gh[1] + (b * e) * gh[2]) * idet,
                                 ((c * h) * gh[0] + (-a * h) * gh[1] + (a * e) * gh[2]) * idet,
                                 ((c * f) * gh[0] + (-a * f) * gh[1] + (b * c) * gh[2]) * idet);
      if (!step.allFinite()) break;
      l -= step;
      const double sn = step.lpNorm<Eigen::Infinity>(), scale = 1.0 + l.lpNorm<Eigen::Infinity>();
      // Converged: the step is below 1e-12 (relative), or Newton is in its
      // quadratic regime (the step shrank 1000x) and the error left after
      // this step, ~ s^3 / s_prev^2, is below 1e-13: saves the confirming step.
      const bool quadratic = it >= 1 && sn < 1e-3 * prev_step && sn * sn * sn < 1e-13 * scale * prev_step * prev_step;
      if (sn < 1e-12 * scale || quadratic) {
        ok = true;
        break;
      }
      prev_step = sn;
    }
    if (!ok || !(l.minCoeff() > 0)) {
      ++*unconverged;
      continue;
    }
    // Deduplicate (double roots of the quartic).
    bool dup = false;
    for (int j = 0; j < n; ++j)
      dup |= std::fabs(out[j].l[0] - l[0]) + std::fabs(out[j].l[1] - l[1]) + std::fabs(out[j].l[2] - l[2]) < 1e-9;
    if (dup) continue;
    out[n].l[0] = l[0];
    out[n].l[1] = l[1];
    out[n].l[2] = l[2];
    if (++n == 4) break;
  }
  return n;
}

double TriangleMinSine(const Vec3& a, const Vec3& b, const Vec3& c, double* area2) {
  const Vec3 ab = b - a, ac = c - a, bc = c - b;
  const double cr = ab.cross(ac).norm();
  *area2 = cr;
  const double lab = ab.norm(), lac = ac.norm(), lbc = bc.norm();
  if (lab == 0 || lac == 0 || lbc == 0) return 0;
  // sin A = |ab x ac| / (|ab||ac|), and the same cross-product magnitude at each vertex.
  return std::min({cr / (lab * lac), cr / (lab * lbc), cr / (lac * lbc)});
}

const TripleRanking& RankingCache::Rank(const Vec3* L, int n, double collinear_sine, int max_triples) {
  const int m = std::min(n, 12);  // RankTriples reads only these
  bool same = n_ == m && collinear_sine_ == collinear_sine && max_triples_ == max_triples;
  for (int i = 0; same && i < m; ++i) same = lm_[i] == L[i];
  if (!same) {
    RankTriples(L, n, collinear_sine, max_triples, &rank_);
    n_ = m;
    collinear_sine_ = collinear_sine;
    max_triples_ = max_triples;
    for (int i = 0; i < m; ++i) lm_[i] = L[i];
  }
  return rank_;
}

void RankTriples(const Vec3* L, int n, double collinear_sine, int max_triples, TripleRanking* out) {
  const int max_t = std::clamp(max_triples, 1, 8);
  out->count = 0;
  out->most_sine = 0;
  out->most_i = 0, out->most_j = 1, out->most_k = 2;
  const int m = std::min(n, 12);
  for (int i = 0; i < m; ++i)
    for (int j = i + 1; j < m; ++j)
      for (int k = j + 1; k < m; ++k) {
        double area2;
        const double sn = TriangleMinSine(L[i], L[j], L[k], &area2);
        if (sn > out->most_sine) out->most_sine = sn, out->most_i = i, out->most_j = j, out->most_k = k;
        if (sn < collinear_sine) continue;
        const Triple t{i, j, k, sn * area2};
        int pos = out->count;
        while (pos > 0 && out->best[pos - 1].score < t.score) --pos;
        if (pos < max_t) {
          for (int q = std::min(out->count, max_t - 1); q > pos; --q) out->best[q] = out->best[q - 1];
          out->best[pos] = t;
          out->count = std::min(out->count + 1, max_t);
        }
      }
}

}  // namespace lps::p3p
