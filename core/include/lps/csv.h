// The CSV formats of the offline tools (documented in README.md):
//   timing: transmitter_id,sweep,receiver_id,t0_ns,t1_ns,t2_ns
//   truth:  transmitter_id,sweep,x,y,z,qw,qx,qy,qz
//   gyro:   t_ns,wx,wy,wz (hub clock; body-frame angular rate, rad/s)
//   pose:   transmitter_id,sweep,status,solver,x,y,z,qw,qx,qy,qz,yaw_deg,pitch_deg,roll_deg,
//           rms_residual_rad,receivers_used,solve_ns,cov_0..cov_35,hits_rejected
#pragma once

#include <lps/simulator.h>
#include <lps/solver.h>
#include <lps/timing.h>

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <map>
#include <string>
#include <vector>

namespace lps {

struct TimedRevolution {
  int transmitter_id = 0;
  int64_t sweep = 0;
  std::vector<TimingHit> hits;
  int first_line = 0;
};

struct CsvReadStats {
  int rows = 0;
  int skipped = 0;
};

// Reads a timing CSV, grouping rows by (transmitter_id, sweep) in order of
// first appearance. A malformed row is reported through `on_error` with
// "file:line: what" and skipped. Returns false only if the file cannot be
// opened or its header is wrong (message in *error).
bool ReadTimingCsv(const std::string& path, std::vector<TimedRevolution>* out, CsvReadStats* stats,
                   const std::function<void(const std::string&)>& on_error, std::string* error);

struct TruthRow {
  int transmitter_id = 0;
  int64_t sweep = 0;
  Pose pose;
};
bool ReadTruthCsv(const std::string& path, std::map<std::pair<int, int64_t>, Pose>* out, CsvReadStats* stats,
                  const std::function<void(const std::string&)>& on_error, std::string* error);

// Reads a gyro CSV (header t_ns,wx,wy,wz). A malformed row (wrong field
// count, a non-number, a time out of range, a rate above 100 rad/s) or a row
// earlier than the one before is reported as "file:line: what" and skipped;
// the rows are returned in time order. False only if the file cannot be
// opened or its header is wrong.
bool ReadRateCsv(const std::string& path, std::vector<TimedRate>* out, CsvReadStats* stats,
                 const std::function<void(const std::string&)>& on_error, std::string* error);
void WriteRateHeader(std::ostream& os);
void WriteRateRow(std::ostream& os, const TimedRate& r);

void WriteTimingHeader(std::ostream& os);
void WriteTimingRows(std::ostream& os, const SimRevolution& rev);
void WriteTruthHeader(std::ostream& os);
void WriteTruthRow(std::ostream& os, int transmitter_id, int64_t sweep, const Pose& p);
void WritePoseHeader(std::ostream& os);
void WritePoseRow(std::ostream& os, int transmitter_id, int64_t sweep, const SolveResult& r, const std::string& solver);

}  // namespace lps
