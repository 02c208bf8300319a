// The body pose CSV (lps_solve --input-format cflog):
//   t_ns,body_id,transmitter_id,status,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,
//   hits_used,hits_rejected,position_sigma_mm,cov_0..cov_35
// t_ns on the input's clock (a Crazyflie log: its microseconds x 1000);
// covariance row-major over (x, y, z, rx, ry, rz) as the transmitter pose CSV;
// a row without a track (BodyEstimate::has_pose false) leaves the pose
// fields empty. Only OK rows are poses to use; the others say why not.
#pragma once

#include <lps/body_tracker.h>

#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

namespace lps {

void WriteBodyPoseHeader(std::ostream& os);
void WriteBodyPoseRow(std::ostream& os, int body_id, const BodyEstimate& e);

struct BodyPoseRow {
  int64_t t_ns = 0;
  int body_id = 0;
  BodyEstimate e;
  bool has_pose = false;
};
// Reads a body pose CSV; a malformed row is reported as "file:line: what" and skipped.
bool ReadBodyPoseCsv(const std::string& path, std::vector<BodyPoseRow>* out, int* skipped,
                     const std::function<void(const std::string&)>& on_error, std::string* error);

}  // namespace lps
