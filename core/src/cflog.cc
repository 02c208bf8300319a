#include <lps/cflog.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <exception>
#include <utility>

namespace lps::cflog {
namespace {

constexpr uint8_t kMagic = 0xBC;
constexpr int kVersion = 2;
constexpr size_t kEventHeaderBytes = 2 + 8;  // id, timestamp_us
constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
constexpr double kStandardGravity = 9.80665;

// CRC-32 tables for slicing by 8 bytes: table[0] is the byte-wise table of
// the reflected polynomial 0xEDB88320 (zlib's); table[k][n] is the CRC of
// byte n followed by k zero bytes.
using CrcTables = std::array<std::array<uint32_t, 256>, 8>;
CrcTables MakeCrcTables() {
  CrcTables t{};
  for (uint32_t n = 0; n < 256; ++n) {
    uint32_t c = n;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    t[0][n] = c;
  }
  for (size_t k = 1; k < 8; ++k)
    for (size_t n = 0; n < 256; ++n) t[k][n] = (t[k - 1][n] >> 8) ^ t[0][t[k - 1][n] & 0xFFu];
  return t;
}

uint16_t U16(const uint8_t* p) { return static_cast<uint16_t>(p[0] | (p[1] << 8)); }
uint32_t U32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) | (static_cast<uint32_t>(p[2]) << 16) |
         (static_cast<uint32_t>(p[3]) << 24);
}
uint64_t U64(const uint8_t* p) { return static_cast<uint64_t>(U32(p)) | (static_cast<uint64_t>(U32(p + 4)) << 32); }
float F32(const uint8_t* p) { return std::bit_cast<float>(U32(p)); }

// Size in bytes of a Python struct code (standard sizes), 0 if not supported.
size_t CodeSize(char code) {
  switch (code) {
    case 'B': case 'b': return 1;
    case 'H': case 'h': return 2;
    case 'I': case 'i': case 'f': return 4;
    case 'Q': case 'q': case 'd': return 8;
    default: return 0;
  }
}

bool Printable(const uint8_t* p, size_t n) {
  return std::all_of(p, p + n, [](uint8_t c) { return c >= 0x20 && c < 0x7F; });
}

std::string Hex32(uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%08x", v);
  return buf;
}

enum class Kind { kOther, kAngle, kFixed, kBeam, kMarker };

struct Field {
  std::string name;
  char code = 0;
  size_t offset = 0;       // within the payload (valid while the type's size is known)
  size_t spec_offset = 0;  // file offset of the "name(T)" string
};

struct EventType {
  uint16_t id = 0;
  std::string name;
  size_t spec_offset = 0;  // file offset of the type's id
  std::vector<Field> fields;
  size_t payload = 0;
  const Field* unsupported = nullptr;  // first field whose code has no known size
  Kind kind = Kind::kOther;
  int64_t count = 0;
  // Payload offsets of the decoded fields; -1 when absent.
  int sensor = -1, basestation = -1, sweep = -1, angle = -1, corrected = -1;
  int state[3] = {-1, -1, -1}, gyro[3] = {-1, -1, -1}, acc[3] = {-1, -1, -1};
  int beam[3] = {-1, -1, -1};
  int mode = -1;
};

// A field a decoded type uses: where its payload offset goes and its code.
struct Want {
  const char* name;
  char code;
  bool required;
  int* offset;
};

class Parser {
 public:
  Parser(const uint8_t* data, size_t size, const std::string& name, Log* log, ReadSummary* summary)
      : data_(data), size_(size), name_(name), log_(log), s_(summary) {}

  bool Run() {
    s_->bytes = static_cast<int64_t>(size_);
    if (!ReadHeader()) {
      for (const EventType& t : types_) s_->events_by_type.emplace(t.name, 0);
      return false;
    }
    ReadEvents();
    for (const EventType& t : types_) s_->events_by_type[t.name] += t.count;
    s_->ok = s_->crc_ok && problem_.empty();
    if (!s_->ok) {
      std::string crc_part;
      if (!s_->crc_ok && crc_checked_)
        crc_part = "offset " + std::to_string(size_ - 4) + ": CRC-32 mismatch (stored " + Hex32(crc_stored_) +
                   ", computed " + Hex32(crc_computed_) + ")";
      if (problem_.empty())
        s_->message = name_ + ": " + crc_part;
      else
        s_->message = name_ + ": " + problem_ + (crc_part.empty() ? "" : "; " + crc_part);
    }
    return s_->ok;
  }

 private:
  bool Fail(size_t offset, const std::string& what) {
    s_->message = name_ + ": offset " + std::to_string(offset) + ": " + what;
    return false;
  }
  bool Cut(size_t offset, const std::string& what) {
    s_->truncated = true;
    return Fail(offset, "header ends inside " + what);
  }

  // A NUL-terminated printable string at pos_; `what` names it for messages.
  bool ReadString(std::string* out, const std::string& what) {
    const uint8_t* begin = data_ + pos_;
    const uint8_t* nul = static_cast<const uint8_t*>(std::memchr(begin, 0, size_ - pos_));
    const size_t n = nul ? static_cast<size_t>(nul - begin) : size_ - pos_;
    if (!Printable(begin, n)) return Fail(pos_, what + " is not printable text (a missing NUL?)");
    if (!nul) return Cut(pos_, what + " (no NUL before the end)");
    if (n == 0) return Fail(pos_, what + " is empty");
    out->assign(reinterpret_cast<const char*>(begin), n);
    pos_ += n + 1;
    return true;
  }

  bool ReadHeader() {
    if (size_ == 0) {
      s_->truncated = true;
      return Fail(0, "file is empty");
    }
    if (data_[0] != kMagic) {
      char buf[64];
      std::snprintf(buf, sizeof buf, "bad magic 0x%02x (expected 0xbc)", data_[0]);
      return Fail(0, buf);
    }
    if (size_ < 5) return Cut(1, "the version and type count");
    const int version = U16(data_ + 1);
    log_->version = version;
    if (version != kVersion)
      return Fail(1, "version " + std::to_string(version) + " is not supported (expected " +
                         std::to_string(kVersion) + ")");
    const int n_types = U16(data_ + 3);
    pos_ = 5;
    for (int k = 0; k < n_types; ++k) {
      const std::string which = "event type " + std::to_string(k + 1) + " of " + std::to_string(n_types);
      EventType t;
      t.spec_offset = pos_;
      if (size_ - pos_ < 2) return Cut(pos_, "the id of " + which);
      t.id = U16(data_ + pos_);
      pos_ += 2;
      if (!ReadString(&t.name, "the name of " + which)) return false;
      if (size_ - pos_ < 2) return Cut(pos_, "the field count of " + t.name);
      const int n_fields = U16(data_ + pos_);
      pos_ += 2;
      for (int f = 0; f < n_fields; ++f) {
        Field field;
        field.spec_offset = pos_;
        std::string spec;
        if (!ReadString(&spec, t.name + ": field " + std::to_string(f + 1) + " of " + std::to_string(n_fields)))
          return false;
        const size_t n = spec.size();
        if (n < 4 || spec[n - 3] != '(' || spec[n - 1] != ')')
          return Fail(field.spec_offset, t.name + ": field '" + spec + "' is not of the form name(T)");
        field.name = spec.substr(0, n - 3);
        field.code = spec[n - 2];
        t.payload += CodeSize(field.code);
        t.fields.push_back(std::move(field));
      }
      for (const EventType& other : types_) {
        if (other.id == t.id)
          return Fail(t.spec_offset, "event type id " + std::to_string(t.id) + " declared twice ('" + other.name +
                                         "', '" + t.name + "')");
        if (other.name == t.name) return Fail(t.spec_offset, "event type '" + t.name + "' declared twice");
      }
      types_.push_back(std::move(t));
    }
    header_end_ = pos_;
    for (EventType& t : types_) {
      size_t off = 0;
      for (Field& f : t.fields) {
        f.offset = off;
        const size_t bytes = CodeSize(f.code);
        if (bytes == 0 && !t.unsupported) t.unsupported = &f;
        off += bytes;
      }
      if (!Layout(&t)) return false;
    }
    for (size_t i = 0; i < types_.size(); ++i) id_to_type_[types_[i].id] = static_cast<int>(i);
    return true;
  }

  // Looks up the fields a decoded type needs and checks their types.
  bool Layout(EventType* t) {
    std::vector<Want> wants;
    if (t->name == "lhAngle") {
      t->kind = Kind::kAngle;
      wants = {{"sensor", 'B', true, &t->sensor},
               {"basestation", 'B', true, &t->basestation},
               {"sweep", 'B', true, &t->sweep},
               {"angle", 'f', true, &t->angle},
               {"correctedAngle", 'f', true, &t->corrected}};
    } else if (t->name == "fixedFrequency") {
      t->kind = Kind::kFixed;
      wants = {{"stateEstimate.x", 'f', false, &t->state[0]}, {"stateEstimate.y", 'f', false, &t->state[1]},
               {"stateEstimate.z", 'f', false, &t->state[2]}, {"gyro.x", 'f', false, &t->gyro[0]},
               {"gyro.y", 'f', false, &t->gyro[1]},           {"gyro.z", 'f', false, &t->gyro[2]},
               {"acc.x", 'f', false, &t->acc[0]},             {"acc.y", 'f', false, &t->acc[1]},
               {"acc.z", 'f', false, &t->acc[2]}};
    } else if (t->name == "lhCrossingBeam") {
      t->kind = Kind::kBeam;
      wants = {{"x", 'f', true, &t->beam[0]}, {"y", 'f', true, &t->beam[1]}, {"z", 'f', true, &t->beam[2]}};
    } else if (t->name == "activeMarkerModeChanged") {
      t->kind = Kind::kMarker;
      wants = {{"mode", 'B', true, &t->mode}};
    } else {
      return true;
    }
    if (t->unsupported)
      return Fail(t->unsupported->spec_offset, t->name + ": field '" + t->unsupported->name +
                                                   "' has unsupported type '" + t->unsupported->code + "'");
    for (const Want& w : wants) {
      const Field* found = nullptr;
      for (const Field& f : t->fields) {
        if (f.name != w.name) continue;
        if (found) return Fail(f.spec_offset, t->name + ": field '" + f.name + "' declared twice");
        found = &f;
      }
      if (!found) {
        if (w.required) return Fail(t->spec_offset, t->name + ": no field '" + w.name + "'");
        continue;
      }
      if (found->code != w.code)
        return Fail(found->spec_offset, t->name + ": field '" + found->name + "' has type '" + found->code +
                                            "', expected '" + w.code + "'");
      *w.offset = static_cast<int>(found->offset);
    }
    return true;
  }

  void ReadEvents() {
    // The CRC covers everything before the last 4 bytes. When it matches, the
    // events end there; when it does not, the file may have been cut before
    // its CRC was written, so events may run to the very end.
    crc_checked_ = size_ >= header_end_ + 4;
    if (crc_checked_) {
      crc_computed_ = Crc32(data_, size_ - 4);
      crc_stored_ = U32(data_ + size_ - 4);
      s_->crc_ok = crc_computed_ == crc_stored_;
    }
    const size_t limit = s_->crc_ok ? size_ - 4 : size_;
    size_t pos = header_end_;
    while (true) {
      const size_t left = limit - pos;
      if (left == 0) {
        if (!s_->crc_ok) Problem(pos, "file ends before its CRC-32", true);
        return;
      }
      if (left < 2)
        return Problem(pos, s_->crc_ok ? "events end inside an event id" : "file ends inside an event or its CRC-32",
                       true);
      const uint16_t id = U16(data_ + pos);
      const int index = id_to_type_[id];
      if (index < 0) {
        // Without a matching CRC, fewer than 4 bytes after the last event that do
        // not start a known event are a cut CRC; exactly 4 are a corrupt one.
        if (!s_->crc_ok && left == 4) return;
        if (!s_->crc_ok && left < 4) return Problem(pos, "file ends inside an event or its CRC-32", true);
        return Problem(pos, "event of unknown type id " + std::to_string(id), false);
      }
      EventType& t = types_[static_cast<size_t>(index)];
      if (t.unsupported)
        return Problem(pos, "event of type '" + t.name + "' cannot be skipped: field '" + t.unsupported->name +
                                "' has unsupported type '" + t.unsupported->code + "'",
                       false);
      const size_t bytes = kEventHeaderBytes + t.payload;
      if (bytes > left) {
        std::string what = "file ends inside an event of type '" + t.name + "' (" + std::to_string(bytes) +
                           " bytes, " + std::to_string(left) + " left)";
        if (s_->crc_ok)
          what = "event of type '" + t.name + "' (" + std::to_string(bytes) + " bytes) runs into the CRC-32";
        return Problem(pos, what, true);
      }
      Decode(t, U64(data_ + pos + 2), data_ + pos + kEventHeaderBytes);
      ++t.count;
      ++s_->events;
      pos += bytes;
    }
  }

  void Problem(size_t offset, const std::string& what, bool truncated) {
    problem_ = "offset " + std::to_string(offset) + ": " + what;
    if (truncated) s_->truncated = true;
  }

  static Eigen::Vector3d Vec(const uint8_t* p, const int off[3]) {
    return Eigen::Vector3d(F32(p + off[0]), F32(p + off[1]), F32(p + off[2]));
  }
  static bool All(const int off[3]) { return off[0] >= 0 && off[1] >= 0 && off[2] >= 0; }

  void Decode(const EventType& t, uint64_t t_us, const uint8_t* p) {
    switch (t.kind) {
      case Kind::kAngle: {
        LhAngle a;
        a.t_us = t_us;
        a.sensor = p[t.sensor];
        a.basestation = p[t.basestation];
        a.sweep = p[t.sweep];
        a.angle = F32(p + t.angle);
        a.corrected = F32(p + t.corrected);
        log_->angles.push_back(a);
        break;
      }
      case Kind::kFixed:
        if (All(t.state)) log_->state_estimate.push_back({t_us, Vec(p, t.state)});
        if (All(t.gyro) && All(t.acc))
          log_->imu.push_back({t_us, Vec(p, t.gyro) * kDegToRad, Vec(p, t.acc) * kStandardGravity});
        break;
      case Kind::kBeam:
        log_->crossing_beam.push_back({t_us, Vec(p, t.beam)});
        break;
      case Kind::kMarker:
        log_->markers.push_back({t_us, p[t.mode]});
        break;
      case Kind::kOther:
        break;
    }
  }

  const uint8_t* data_;
  size_t size_;
  const std::string& name_;
  Log* log_;
  ReadSummary* s_;
  size_t pos_ = 0;  // header cursor
  size_t header_end_ = 0;
  std::vector<EventType> types_;
  std::vector<int> id_to_type_ = std::vector<int>(65536, -1);
  bool crc_checked_ = false;
  uint32_t crc_stored_ = 0, crc_computed_ = 0;
  std::string problem_;  // the first problem in the event area ("offset N: what")
};

}  // namespace

uint32_t Crc32(const uint8_t* data, size_t size, uint32_t crc) {
  static const CrcTables t = MakeCrcTables();
  uint32_t c = ~crc;
  for (; size >= 8; data += 8, size -= 8) {
    const uint32_t lo = U32(data) ^ c, hi = U32(data + 4);
    c = t[7][lo & 0xFF] ^ t[6][(lo >> 8) & 0xFF] ^ t[5][(lo >> 16) & 0xFF] ^ t[4][lo >> 24] ^ t[3][hi & 0xFF] ^
        t[2][(hi >> 8) & 0xFF] ^ t[1][(hi >> 16) & 0xFF] ^ t[0][hi >> 24];
  }
  for (; size > 0; ++data, --size) c = t[0][(c ^ *data) & 0xFFu] ^ (c >> 8);
  return ~c;
}

bool ParseLog(const uint8_t* data, size_t size, const std::string& name_for_messages, Log* log,
              ReadSummary* summary) {
  ReadSummary local;
  ReadSummary* s = summary ? summary : &local;
  *s = ReadSummary{};
  if (!log) {
    s->message = name_for_messages + ": no Log to read into";
    return false;
  }
  *log = Log{};
  if (!data && size > 0) {
    s->message = name_for_messages + ": no data";
    return false;
  }
  try {
    return Parser(data, size, name_for_messages, log, s).Run();
  } catch (const std::exception& e) {
    s->ok = false;
    s->message = name_for_messages + ": " + e.what();
    return false;
  }
}

bool ReadLog(const std::string& path, Log* log, ReadSummary* summary) {
  ReadSummary local;
  ReadSummary* s = summary ? summary : &local;
  *s = ReadSummary{};
  if (log) *log = Log{};
  auto fail = [&](const std::string& what) {
    s->message = path + ": " + what;
    return false;
  };
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return fail(std::string("cannot open: ") + std::strerror(errno));
  std::vector<uint8_t> data;
  bool read_ok = true;
  std::string error;
  struct stat st;
  if (::fstat(fd, &st) != 0) {
    read_ok = false;
    error = std::string("cannot stat: ") + std::strerror(errno);
  } else if (!S_ISREG(st.st_mode)) {
    read_ok = false;
    error = "not a regular file";
  } else {
    try {
      data.resize(static_cast<size_t>(st.st_size));
    } catch (const std::exception&) {
      read_ok = false;
      error = "cannot hold " + std::to_string(st.st_size) + " bytes in memory";
    }
    size_t got = 0;
    while (read_ok && got < data.size()) {
      const ssize_t n = ::read(fd, data.data() + got, data.size() - got);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) {
        read_ok = false;
        error = std::string("read error: ") + std::strerror(errno);
      } else if (n == 0) {
        data.resize(got);  // the file shrank while being read
        break;
      } else {
        got += static_cast<size_t>(n);
      }
    }
  }
  ::close(fd);
  if (!read_ok) return fail(error);
  return ParseLog(data.data(), data.size(), path, log, s);
}

std::vector<Revolution> GroupRevolutions(const std::vector<LhAngle>& angles, GroupSummary* summary,
                                         uint64_t burst_gap_us, uint64_t repeat_max_gap_us) {
  GroupSummary local;
  GroupSummary& s = summary ? *summary : local;
  s = GroupSummary{};

  struct Burst {
    Revolution rev;
    uint64_t last_t_us = 0;
    size_t first_index = 0;
  };
  struct Station {
    bool open = false;
    Burst burst;
    bool has_previous = false;
    Revolution previous;  // the station's last kept revolution
  };
  std::vector<Station> stations(256);
  std::vector<std::pair<size_t, Revolution>> kept;

  auto same = [](const Revolution& a, const Revolution& b) {
    for (int k = 0; k < 4; ++k) {
      if (a.mask[k] != b.mask[k]) return false;
      for (int m = 0; m < 2; ++m) {
        if (!(a.mask[k] & (1 << m))) continue;
        if (std::bit_cast<uint32_t>(a.angle[k][m]) != std::bit_cast<uint32_t>(b.angle[k][m]) ||
            std::bit_cast<uint32_t>(a.corrected[k][m]) != std::bit_cast<uint32_t>(b.corrected[k][m]))
          return false;
      }
    }
    return true;
  };
  auto close = [&](Station& st) {
    const Revolution& rev = st.burst.rev;
    const bool repeat = st.has_previous && rev.t_us >= st.previous.t_us &&
                        rev.t_us - st.previous.t_us < repeat_max_gap_us && same(rev, st.previous);
    if (repeat) {
      ++s.repeats_dropped;
    } else {
      bool complete = true;
      for (int k = 0; k < 4; ++k) complete = complete && rev.mask[k] == 3;
      if (!complete) ++s.incomplete;
      kept.emplace_back(st.burst.first_index, rev);
      st.previous = rev;
      st.has_previous = true;
    }
    st.open = false;
  };

  for (size_t i = 0; i < angles.size(); ++i) {
    const LhAngle& a = angles[i];
    if (a.sensor > 3 || a.sweep > 1) {
      ++s.invalid;
      continue;
    }
    Station& st = stations[a.basestation];
    const uint8_t bit = static_cast<uint8_t>(1u << a.sweep);
    if (st.open) {
      const bool in_time = a.t_us >= st.burst.last_t_us && a.t_us - st.burst.last_t_us < burst_gap_us;
      const bool seen = (st.burst.rev.mask[a.sensor] & bit) != 0;
      if (in_time && seen) ++s.duplicate_hits;
      if (!in_time || seen) close(st);
    }
    if (!st.open) {
      st.open = true;
      st.burst = Burst{};
      st.burst.rev.t_us = a.t_us;
      st.burst.rev.basestation = a.basestation;
      st.burst.first_index = i;
    }
    Revolution& rev = st.burst.rev;
    rev.mask[a.sensor] |= bit;
    rev.angle[a.sensor][a.sweep] = a.angle;
    rev.corrected[a.sensor][a.sweep] = a.corrected;
    st.burst.last_t_us = a.t_us;
  }
  for (Station& st : stations)
    if (st.open) close(st);

  std::sort(kept.begin(), kept.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
  std::vector<Revolution> out;
  out.reserve(kept.size());
  for (auto& k : kept) out.push_back(k.second);
  s.revolutions = static_cast<int64_t>(out.size());
  return out;
}

}  // namespace lps::cflog
