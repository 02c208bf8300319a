// The measurement model of a fixed transmitter, either kind (FixedTransmitter::
// Model), in the transmitter's own frame: the rotor angle at which sweep m
// reaches a point q, its gradient in q, and the line of points that two
// measured angles put a receiver on. The body tracker, the simulator and the
// track start use these and nothing model-specific.
//
//  - Lighthouse v2: the raw angle with the station's factory terms
//    (lps/lighthouse.h), in reach in front of the station (x > 0, within
//    60 deg of its axis); the line through the rotor from the corrected
//    angles.
//  - wMPS planes: the hit angle of plane m (lps/hit_model.h, the model of
//    docs/model.md that the moving-transmitter geometry uses), in reach where
//    the turning plane passes through q and within the fan's elevation
//    limits; the line where the two planes, each turned to its angle, meet.
#pragma once

#include <lps/site.h>
#include <lps/types.h>

#include <Eigen/Core>

namespace lps {

// Whether sweep `sweep` of `tx` reaches the point q (transmitter frame):
// within the field of view (Lighthouse: 60 deg off the station's axis;
// wMPS: the fan's elevation limits) and where the angle is defined.
bool FixedInReach(const FixedTransmitter& tx, const Vec3& q, int sweep);

// The angle (rad) sweep `sweep` measures at q and, if grad is not null, its
// gradient with respect to q. False where the angle is not defined (behind
// a Lighthouse station or on its axis; where a wMPS plane never passes);
// nothing is written then. The field of view is not checked: a hit that
// was measured is modelled.
bool FixedAngle(const FixedTransmitter& tx, const Vec3& q, int sweep, double* angle,
                Eigen::RowVector3d* grad = nullptr);

// The line (transmitter frame) of the points at which the two sweeps
// measure angle[0] and angle[1]: origin + s dir, dir unit. False when the
// angles give no line (the planes parallel).
bool FixedLine(const FixedTransmitter& tx, const double angle[2], Vec3* origin, Vec3* dir);

}  // namespace lps
