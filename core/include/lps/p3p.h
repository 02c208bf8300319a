// Non-central three-point ranging for the rotary-laser transmitter.
//
// Each receiver lies on an exactly known body-frame line P_i = p_i + l_i f_i
// (wMPS eq. 26 with the offsets d_m kept). The inter-landmark distances
// |P_i - P_j| = D_ij (wMPS eq. 29) then fix the three l_i up to a finite set.
//
// Method: the central P3P (lines through the origin, f_i as bearings) is
// reduced to a quartic by the ratios u = s2/s1, v = s3/s1 (Grunert 1841, as
// reviewed by Haralick et al., IJCV 1994); every real root gives a seed that
// Newton's method carries to the exact non-central solution of the three
// quadrics |p_i + l_i f_i - p_j - l_j f_j|^2 = D_ij^2. Because the lines pass
// within |d_2| (2.7 mm) of the origin, the seeds lie within a few millimetres
// of the exact roots and Newton converges in 2-4 steps.
//
// Preconditions: the three landmarks are not collinear; f_i are unit.
#pragma once

#include <lps/types.h>

namespace lps::p3p {

struct Line {
  Vec3 p;  // point on the line (closest to the origin)
  Vec3 f;  // unit direction, towards the receiver
};

struct Ranges {
  double l[3];
};

// Fills up to 4 solutions with positive ranges; returns their number.
// `unconverged` counts real seeds Newton could not carry to the exact system.
int SolveRanges(const Line lines[3], const Vec3 landmarks[3], Ranges out[4], int* unconverged);

// Receiver triples for P3P, best-conditioned first. A triple whose landmark
// triangle has a smallest angle with sine below `collinear_sine` is skipped
// as collinear; the rest are ranked by (smallest sine x twice the area).
// Only the first 12 landmarks are searched (220 triples).
struct Triple {
  int i, j, k;
  double score;
};
struct TripleRanking {
  Triple best[8];
  int count = 0;             // 0: every triple is collinear
  int most_i = 0, most_j = 1, most_k = 2;  // the least collinear triple, for messages
  double most_sine = 0;
};
// Fills up to min(max_triples, 8) triples of `landmarks[0..n)`.
void RankTriples(const Vec3* landmarks, int n, double collinear_sine, int max_triples, TripleRanking* out);

// RankTriples with the last result kept: a transmitter usually sees the same
// receivers, in the same order, revolution after revolution, and the ranking
// depends only on their surveyed positions (compared exactly). One per
// solver instance; not thread-safe.
class RankingCache {
 public:
  const TripleRanking& Rank(const Vec3* landmarks, int n, double collinear_sine, int max_triples);

 private:
  Vec3 lm_[12];
  int n_ = -1, max_triples_ = 0;
  double collinear_sine_ = 0;
  TripleRanking rank_;
};

// A pose candidate from one P3P root of one ranked triple.
struct Candidate {
  Pose pose;
  double score = 0;  // the caller's fit measure, smaller is better
  int triple = 0;    // index into TripleRanking::best
  double l[3] = {0, 0, 0};  // the root's ranges along the triple's lines
};
inline constexpr int kMaxCandidates = 4 * 8;

// For each ranked triple in turn: every P3P root (SolveRanges), body points
// on the lines, `align(body[3], nav[3], &pose)` (false = skip), and
// `score(pose)`. Stops after the first triple when `first_only` (exactly three
// receivers: every root fits), else after the first triple that produced a
// candidate with score <= good_score. Returns the number of candidates.
template <class Align, class Score>
int EnumerateCandidates(const Line* lines, const Vec3* landmarks, const TripleRanking& rank, bool first_only,
                        double good_score, Align align, Score score, Candidate* out, int* unconverged,
                        int* triples_tried) {
  int nc = 0;
  *unconverged = 0;
  *triples_tried = 0;
  for (int t = 0; t < rank.count; ++t) {
    const int idx[3] = {rank.best[t].i, rank.best[t].j, rank.best[t].k};
    const Line L[3] = {lines[idx[0]], lines[idx[1]], lines[idx[2]]};
    const Vec3 X[3] = {landmarks[idx[0]], landmarks[idx[1]], landmarks[idx[2]]};
    Ranges r[4];
    int unc = 0;
    const int k = SolveRanges(L, X, r, &unc);
    *unconverged += unc;
    ++*triples_tried;
    bool good = false;
    for (int c = 0; c < k && nc < kMaxCandidates; ++c) {
      Vec3 B[3];
      for (int q = 0; q < 3; ++q) B[q] = L[q].p + r[c].l[q] * L[q].f;
      Candidate& cand = out[nc];
      if (!align(B, X, &cand.pose)) continue;
      cand.score = score(cand.pose);
      cand.triple = t;
      for (int q = 0; q < 3; ++q) cand.l[q] = r[c].l[q];
      good |= cand.score <= good_score;
      ++nc;
    }
    if (first_only || good) break;
  }
  return nc;
}

// Smallest sine of a triangle's angles, and twice its area.
double TriangleMinSine(const Vec3& a, const Vec3& b, const Vec3& c, double* area2);

// Real roots of c[0] + c[1] x + ... + c[deg] x^deg (deg <= 4), plus for each
// complex pair the two seeds re -+ |im|; `roots` holds up to 8. Returns the count.
int RealRoots(const double* c, int deg, double* roots);

}  // namespace lps::p3p
