// The angle CSV: rotor angles of hits on a body's sensors, with the instant
// of each hit, for transmitters without a strobe (Lighthouse and the like:
// a transmitter is identified by its id and its rotor period, docs/bodies.md).
//   t_ns,transmitter_id,sensor,sweep,angle_rad
// t_ns: the hit's instant on the receiver's clock (integer nanoseconds);
// sensor: the body's sensor index; sweep: 0 or 1; angle_rad: the raw rotor
// angle. Rows need not be grouped; each transmitter's hits are split into
// revolutions where a (sensor, sweep) repeats or more than 3/4 of its period
// has passed since the revolution's first hit.
#pragma once

#include <lps/body_tracker.h>
#include <lps/csv.h>
#include <lps/site.h>

#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

namespace lps {

// Reads an angle CSV into revolutions of `site`'s transmitters, in time
// order. A malformed row (field count, a non-number, an unknown transmitter,
// a sweep other than 0 or 1, a negative sensor, a non-finite angle, a time
// before the previous row of the same transmitter) is reported as
// "file:line: what" and skipped. False only if the file cannot be opened or
// its header is wrong.
bool ReadAngleCsv(const std::string& path, const SiteConfig& site, std::vector<AngleRevolution>* out,
                  CsvReadStats* stats, const std::function<void(const std::string&)>& on_error, std::string* error);

void WriteAngleHeader(std::ostream& os);
// One row per hit of `rev` in time order, its instant rounded to the nanosecond.
void WriteAngleRows(std::ostream& os, const AngleRevolution& rev);

}  // namespace lps
