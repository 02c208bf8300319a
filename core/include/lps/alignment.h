// Frame alignment: the rigid transform taking body-frame points to their
// surveyed navigation-frame positions (wMPS stage 2).
#pragma once

#include <lps/types.h>

namespace lps {

// wMPS eq. 7-13: C from the triads (P1P2, P2P3, Q = P1P2 x P2P3) in both
// frames (eq. 8-11), projected onto SO(3) by SVD; T as the mean of the three
// point pairs (eq. 13). Returns false if the body points are collinear.
bool AlignThreePoints(const Vec3 body[3], const Vec3 nav[3], Pose* pose);

// Least-squares rigid alignment of n >= 3 pairs (Kabsch/Umeyama without
// scale): minimises sum |nav_i - (C body_i + T)|^2 over SO(3) x R^3.
// Returns false if the points are collinear (rank < 2).
bool AlignPoints(const Vec3* body, const Vec3* nav, int n, Pose* pose);

// Nearest rotation (in Frobenius norm) to a 3x3 matrix, det = +1.
Mat3 ProjectToSO3(const Mat3& M);

}  // namespace lps
