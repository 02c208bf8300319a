// Writes the generated seed inputs of the harnesses (bench/fuzz/README.md):
//   fuzz_make_seeds <corpus dir>   ->  <dir>/timing_csv/*.csv, <dir>/sample/*.bin
// from simulated revolutions of the reference configuration (config/lps.yaml,
// circle trajectory, seed 7). The config corpus is hand-written YAML.
#include "fuzz_util.h"
#include "sample_codec.h"

#include <lps/config.h>
#include <lps/csv.h>
#include <lps/simulator.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

namespace fs = std::filesystem;

namespace {

void Write(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary);
  f << bytes;
  std::cout << p.string() << " (" << bytes.size() << " bytes)\n";
}

lps::node::TimingSample ToSample(const lps::SimRevolution& r) {
  lps::node::TimingSample s;
  s.transmitter_id = r.transmitter_id;
  s.sweep = r.sweep;
  s.hits = r.hits;
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: fuzz_make_seeds <corpus dir>\n";
    return 2;
  }
  const fs::path dir = argv[1];
  const lps::Config cfg = lps::LoadConfig(lps::fuzz::ReferenceConfigPath());
  const auto& tx = cfg.transmitters[0];
  lps::SimOptions so;
  so.seed = 7;
  lps::Simulator sim(tx.calib, cfg.landmarks, so);
  auto revs = sim.Run(lps::CircleWeave{}, 4);
  for (auto& r : revs) r.transmitter_id = tx.calib.id;

  fs::create_directories(dir / "timing_csv");
  fs::create_directories(dir / "sample");
  {
    std::ostringstream os;
    lps::WriteTimingHeader(os);
    for (int i = 0; i < 2; ++i) lps::WriteTimingRows(os, revs[i]);
    Write(dir / "timing_csv" / "two_revolutions.csv", os.str());
  }
  {
    std::ostringstream os;  // one revolution with bad rows among good ones
    lps::WriteTimingHeader(os);
    lps::WriteTimingRows(os, revs[0]);
    os << "1,0,7,1,2\n1,x,1,1,1,1\n\n1,0,1,-5,1,9223372036854775807\r\n";
    Write(dir / "timing_csv" / "bad_rows.csv", os.str());
  }
  {
    std::ostringstream os;
    lps::WriteTruthHeader(os);
    lps::WriteTruthRow(os, tx.calib.id, revs[0].sweep, revs[0].truth);
    lps::WriteTruthRow(os, tx.calib.id, revs[1].sweep, revs[1].truth);
    Write(dir / "timing_csv" / "truth.csv", os.str());
  }
  for (int flags = 0; flags < 2; ++flags) {
    std::string b(1, static_cast<char>(flags));
    for (int i = 0; i < 3; ++i) lps::fuzz::EncodeSample(ToSample(revs[i]), &b);
    Write(dir / "sample" / ("three_revolutions_" + std::string(flags ? "worker" : "inline") + ".bin"), b);
  }
  {
    std::string b(1, '\0');
    lps::fuzz::EncodeSample(ToSample(revs[3]), &b);
    Write(dir / "sample" / "one_revolution.bin", b);
  }
  {
    std::string b(1, '\0');  // a sweep jump, then a restart at 0, then an unknown transmitter
    auto s = ToSample(revs[0]);
    s.sweep = 1000000;
    lps::fuzz::EncodeSample(s, &b);
    s.sweep = 0;
    lps::fuzz::EncodeSample(s, &b);
    s.transmitter_id = 2;
    lps::fuzz::EncodeSample(s, &b);
    Write(dir / "sample" / "sweeps_and_ids.bin", b);
  }
  {
    std::string b(1, '\0');  // three hits only (the closed form's minimum), then 70 hits from one record
    auto s = ToSample(revs[1]);
    s.hits.resize(3);
    lps::fuzz::EncodeSample(s, &b);
    s.hits.resize(1);
    lps::fuzz::EncodeSample(s, &b);
    b[b.size() - lps::fuzz::kHitBytes - 1] = 70;  // nhits = 70, one record: repeated (sample_codec.h)
    Write(dir / "sample" / "few_and_many_hits.bin", b);
  }
  return 0;
}
