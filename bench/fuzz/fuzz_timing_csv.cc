// libFuzzer harness 1: the offline timing CSV reader (lps::ReadTimingCsv, as
// lps_solve reads timing.csv; lps::ReadTruthCsv on the same bytes), then the
// timing -> angle conversion of every revolution read (OmegaEstimator +
// TimingToAngles at the reference transmitter's nominal speed, 30 rev/s, as
// lps_solve does).
//
// The input is the whole file. The reader takes a path, so the bytes go to a
// memfd opened as /proc/self/fd/N (no disk I/O).
//
// Checks beyond ASan/UBSan: the row counts add up (rows = skipped + hits
// kept), every revolution has at least one hit, and an accepted hit gives
// finite angles in [0, 2 pi).
#include "fuzz_util.h"

#include <lps/csv.h>
#include <lps/timing.h>
#include <lps/types.h>

#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace {

const std::string& FilePath() {
  static const std::string path = [] {
    const int fd = memfd_create("lps_fuzz_timing_csv", 0);
    LPS_FUZZ_CHECK(fd >= 0, "memfd_create failed");
    return "/proc/self/fd/" + std::to_string(fd);
  }();
  return path;
}

void WriteInput(const std::string& path, const uint8_t* data, size_t size) {
  const int fd = std::stoi(path.substr(path.rfind('/') + 1));
  LPS_FUZZ_CHECK(ftruncate(fd, 0) == 0, "ftruncate");
  size_t off = 0;
  while (off < size) {
    const ssize_t n = pwrite(fd, data + off, size - off, static_cast<off_t>(off));
    LPS_FUZZ_CHECK(n > 0, "pwrite");
    off += static_cast<size_t>(n);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = FilePath();
  WriteInput(path, data, size);
  constexpr double kOmega = 30 * lps::kTwoPi;  // config/lps.yaml: rev_per_s 30
  constexpr double kTolerance = 0.001;

  std::vector<lps::TimedRevolution> revs;
  lps::CsvReadStats stats;
  int errors = 0;
  std::string error;
  const auto on_error = [&](const std::string& m) {
    LPS_FUZZ_CHECK(!m.empty(), "empty row error");
    ++errors;
  };
  if (lps::ReadTimingCsv(path, &revs, &stats, on_error, &error)) {
    size_t hits = 0;
    for (const auto& r : revs) {
      LPS_FUZZ_CHECK(!r.hits.empty(), "revolution without hits");
      hits += r.hits.size();
    }
    LPS_FUZZ_CHECK(stats.skipped == errors, "skipped %d, reported %d", stats.skipped, errors);
    LPS_FUZZ_CHECK(static_cast<size_t>(stats.rows - stats.skipped) == hits, "rows %d skipped %d hits %zu", stats.rows,
                   stats.skipped, hits);
    lps::OmegaEstimator est(kOmega, kTolerance);
    std::string why;
    for (const auto& r : revs) {
      const double omega = est.Update(r.hits[0].t0);
      LPS_FUZZ_CHECK(std::isfinite(omega) && omega > 0, "omega %g", omega);
      LPS_FUZZ_CHECK(std::fabs(omega / kOmega - 1) <= kTolerance + 1e-12, "omega %g outside the tolerance", omega);
      for (const auto& h : r.hits) {
        double th[2];
        if (lps::TimingToAngles(h, omega, &th[0], &th[1], &why)) {
          for (double t : th) LPS_FUZZ_CHECK(std::isfinite(t) && t >= 0 && t < lps::kTwoPi, "theta %.17g", t);
        } else {
          LPS_FUZZ_CHECK(!why.empty(), "rejected without a message");
        }
      }
    }
  } else {
    LPS_FUZZ_CHECK(!error.empty(), "failed without a message");
  }

  std::map<std::pair<int, int64_t>, lps::Pose> truth;
  lps::CsvReadStats ts;
  error.clear();
  errors = 0;
  if (lps::ReadTruthCsv(path, &truth, &ts, on_error, &error)) {
    LPS_FUZZ_CHECK(ts.skipped == errors, "truth: skipped %d, reported %d", ts.skipped, errors);
    for (const auto& [k, p] : truth)
      LPS_FUZZ_CHECK(p.C.allFinite() && p.T.allFinite(), "truth pose not finite");
  }
  return 0;
}
