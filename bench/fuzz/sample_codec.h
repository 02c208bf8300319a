// Binary encoding of TimingSamples in the inputs of fuzz_sample (and the seed
// generator fuzz_make_seeds). Little-endian, no padding:
//
//   uint8 flags                                    (bit 0: direct dispatcher in WORKER mode, else INLINE;
//                                                   bit 1: gyro samples made of each sample's hits, fuzz_sample.cc)
//   then samples until the input ends:
//     int32 transmitter_id, int64 sweep, uint8 nhits,
//     nhits x { int32 receiver_id, int64 t0, int64 t1, int64 t2 }
//
// A sample whose hit records run past the end of the input keeps the hits
// decoded so far and is padded to nhits by repeating them cyclically (so a
// short input can still carry 65..255 hits: TOO_MANY_HITS, duplicates). A
// trailing partial sample header is ignored. Every int64 is taken verbatim,
// extremes included.
#pragma once

#include <lps_node/sample.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace lps::fuzz {

constexpr size_t kSampleHeaderBytes = 4 + 8 + 1;
constexpr size_t kHitBytes = 4 + 8 + 8 + 8;

class Reader {
 public:
  Reader(const uint8_t* d, size_t n) : d_(d), n_(n) {}
  size_t left() const { return n_ - pos_; }
  template <class T>
  T Get() {
    T v{};
    std::memcpy(&v, d_ + pos_, sizeof v);  // callers check left() first
    pos_ += sizeof v;
    return v;
  }

 private:
  const uint8_t* d_;
  size_t n_, pos_ = 0;
};

inline void DecodeSamples(const uint8_t* data, size_t size, uint8_t* flags, std::vector<node::TimingSample>* out) {
  out->clear();
  *flags = 0;
  if (size == 0) return;
  Reader r(data, size);
  *flags = r.Get<uint8_t>();
  while (r.left() >= kSampleHeaderBytes) {
    node::TimingSample s;
    s.transmitter_id = r.Get<int32_t>();
    s.sweep = r.Get<int64_t>();
    const int n = r.Get<uint8_t>();
    for (int i = 0; i < n && r.left() >= kHitBytes; ++i) {
      TimingHit h;
      h.receiver_id = r.Get<int32_t>();
      h.t0 = r.Get<int64_t>();
      h.t1 = r.Get<int64_t>();
      h.t2 = r.Get<int64_t>();
      s.hits.push_back(h);
    }
    const size_t have = s.hits.size();
    for (size_t i = have; have > 0 && i < static_cast<size_t>(n); ++i) s.hits.push_back(s.hits[i % have]);
    out->push_back(std::move(s));
  }
}

template <class T>
void Put(std::string* out, T v) {
  char b[sizeof v];
  std::memcpy(b, &v, sizeof v);
  out->append(b, sizeof v);
}

inline void EncodeSample(const node::TimingSample& s, std::string* out) {
  Put<int32_t>(out, s.transmitter_id);
  Put<int64_t>(out, s.sweep);
  Put<uint8_t>(out, static_cast<uint8_t>(s.hits.size()));
  for (const TimingHit& h : s.hits) {
    Put<int32_t>(out, h.receiver_id);
    Put<int64_t>(out, h.t0);
    Put<int64_t>(out, h.t1);
    Put<int64_t>(out, h.t2);
  }
}

}  // namespace lps::fuzz
