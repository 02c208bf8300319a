#include <lps/p3p.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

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
    case 4: n = CompanionRoots<4>(c, roots); break;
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
    for (int it = 0; it < 12; ++it) {
      Vec3 P[3];
      for (int i = 0; i < 3; ++i) P[i] = L[i].p + l[i] * L[i].f;
      const Vec3 d01 = P[0] - P[1], d02 = P[0] - P[2], d12 = P[1] - P[2];
      Eigen::Vector3d g(d01.squaredNorm() - D12, d02.squaredNorm() - D13, d12.squaredNorm() - D23);
      Eigen::Matrix3d J;
      J << 2 * d01.dot(L[0].f), -2 * d01.dot(L[1].f), 0, 2 * d02.dot(L[0].f), 0, -2 * d02.dot(L[2].f), 0,
          2 * d12.dot(L[1].f), -2 * d12.dot(L[2].f);
      Eigen::PartialPivLU<Eigen::Matrix3d> lu(J);
      const Eigen::Vector3d step = lu.solve(g);
      if (!step.allFinite()) break;
      l -= step;
      if (step.lpNorm<Eigen::Infinity>() < 1e-12 * (1.0 + l.lpNorm<Eigen::Infinity>())) {
        ok = true;
        break;
      }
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
