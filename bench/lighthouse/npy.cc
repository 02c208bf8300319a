#include "npy.h"

#include <bit>
#include <cctype>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <string_view>

namespace lps::bench {
namespace {

// The .npy layout: "\x93NUMPY", major and minor version bytes, the header
// length (uint16 little-endian in 1.0, uint32 in 2.0 and 3.0), the header (a
// Python dict literal: 'descr', 'fortran_order', 'shape'), then the data.
constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicLen = 6;

uint64_t LoadLE(const unsigned char* p, int bytes) {
  uint64_t v = 0;
  for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

// The value after 'key': in the header dict, with leading blanks skipped;
// npos if the key is missing.
size_t ValueOf(std::string_view h, std::string_view key) {
  for (char q : {'\'', '"'}) {
    std::string k;
    k.reserve(key.size() + 2);
    k.push_back(q);
    k.append(key);
    k.push_back(q);
    size_t at = h.find(k);
    if (at == std::string_view::npos) continue;
    at = h.find(':', at + k.size());
    if (at == std::string_view::npos) return at;
    ++at;
    while (at < h.size() && std::isspace(static_cast<unsigned char>(h[at]))) ++at;
    return at;
  }
  return std::string_view::npos;
}

struct Header {
  std::string descr;
  bool fortran = false;
  std::vector<int64_t> shape;
};

bool ParseHeader(std::string_view h, Header* out, std::string* why) {
  size_t at = ValueOf(h, "descr");
  if (at == std::string_view::npos || at >= h.size() || (h[at] != '\'' && h[at] != '"')) {
    *why = "header has no 'descr' string";
    return false;
  }
  const size_t end = h.find(h[at], at + 1);
  if (end == std::string_view::npos) {
    *why = "header's 'descr' string is not terminated";
    return false;
  }
  out->descr = std::string(h.substr(at + 1, end - at - 1));

  at = ValueOf(h, "fortran_order");
  if (at == std::string_view::npos) {
    *why = "header has no 'fortran_order'";
    return false;
  }
  if (h.substr(at, 4) == "True") {
    out->fortran = true;
  } else if (h.substr(at, 5) == "False") {
    out->fortran = false;
  } else {
    *why = "header's 'fortran_order' is neither True nor False";
    return false;
  }

  at = ValueOf(h, "shape");
  if (at == std::string_view::npos || at >= h.size() || h[at] != '(') {
    *why = "header has no 'shape' tuple";
    return false;
  }
  const size_t close = h.find(')', at);
  if (close == std::string_view::npos) {
    *why = "header's 'shape' tuple is not terminated";
    return false;
  }
  out->shape.clear();
  size_t i = at + 1;
  while (i < close) {
    while (i < close && (std::isspace(static_cast<unsigned char>(h[i])) || h[i] == ',')) ++i;
    if (i >= close) break;
    if (!std::isdigit(static_cast<unsigned char>(h[i]))) {
      *why = "header's 'shape' is not a tuple of non-negative integers";
      return false;
    }
    int64_t v = 0;
    while (i < close && std::isdigit(static_cast<unsigned char>(h[i]))) {
      if (v > (std::numeric_limits<int64_t>::max() - 9) / 10) {
        *why = "header's 'shape' has a dimension too large";
        return false;
      }
      v = v * 10 + (h[i] - '0');
      ++i;
    }
    out->shape.push_back(v);
  }
  return true;
}

std::string ShapeText(const std::vector<int64_t>& s) {
  std::string t = "(";
  for (size_t i = 0; i < s.size(); ++i) t += (i ? ", " : "") + std::to_string(s[i]);
  return t + (s.size() == 1 ? ",)" : ")");
}

}  // namespace

bool ReadNpy2d(const std::string& path, std::vector<double>* data, int* rows, int* cols, std::string* error) {
  std::vector<double> tmp;
  int r = 0, c = 0;
  auto fail = [&](const std::string& m) {
    if (error) *error = path + ": " + m;
    if (data) data->clear();
    if (rows) *rows = 0;
    if (cols) *cols = 0;
    return false;
  };
  if (!data || !rows || !cols) return fail("ReadNpy2d needs data, rows and cols");

  std::ifstream in(path, std::ios::binary);
  if (!in) return fail(std::string("cannot open (") + std::strerror(errno) + ")");
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return fail("read error");
  const auto* u = reinterpret_cast<const unsigned char*>(bytes.data());

  if (bytes.size() < kMagicLen + 2 || bytes.compare(0, kMagicLen, kMagic, kMagicLen) != 0)
    return fail("not a NumPy .npy file (bad magic; expected \\x93NUMPY)");
  const int major = u[6], minor = u[7];
  if (major < 1 || major > 3 || minor != 0)
    return fail("unsupported .npy format version " + std::to_string(major) + "." + std::to_string(minor) +
                " (1.0, 2.0 and 3.0 are read)");
  const int len_bytes = major == 1 ? 2 : 4;
  const size_t header_at = kMagicLen + 2 + len_bytes;
  if (bytes.size() < header_at) return fail("truncated header (no header length)");
  const uint64_t header_len = LoadLE(u + kMagicLen + 2, len_bytes);
  if (bytes.size() - header_at < header_len)
    return fail("truncated header (" + std::to_string(header_len) + " bytes announced, " +
                std::to_string(bytes.size() - header_at) + " present)");
  const std::string_view header(bytes.data() + header_at, header_len);
  Header h;
  std::string why;
  if (!ParseHeader(header, &h, &why)) return fail(why);

  int item = 0;
  if (h.descr == "<f8") {
    item = 8;
  } else if (h.descr == "<f4") {
    item = 4;
  } else {
    return fail("unsupported dtype '" + h.descr + "' (little-endian float64 '<f8' or float32 '<f4' is read)");
  }
  if (h.fortran) return fail("Fortran-ordered array (fortran_order: True); save it in C order (np.ascontiguousarray)");
  if (h.shape.size() != 2) return fail("shape " + ShapeText(h.shape) + " is not 2-D");
  if (h.shape[0] > std::numeric_limits<int>::max() || h.shape[1] > std::numeric_limits<int>::max())
    return fail("shape " + ShapeText(h.shape) + " is too large");
  r = static_cast<int>(h.shape[0]);
  c = static_cast<int>(h.shape[1]);
  const uint64_t count = static_cast<uint64_t>(r) * static_cast<uint64_t>(c);
  const uint64_t have = bytes.size() - header_at - header_len;
  if (count > have / item || count * item != have) {
    const std::string kind = item == 8 ? "float64" : "float32";
    return fail(std::string(count * item > have ? "truncated data" : "data longer than the header says") + ": shape " +
                ShapeText(h.shape) + " of " + kind + " is " + std::to_string(count * item) + " bytes, the file has " +
                std::to_string(have) + " after the header");
  }

  tmp.resize(count);
  const unsigned char* p = u + header_at + header_len;
  for (uint64_t i = 0; i < count; ++i, p += item) {
    if (item == 8) {
      tmp[i] = std::bit_cast<double>(LoadLE(p, 8));
    } else {
      tmp[i] = static_cast<double>(std::bit_cast<float>(static_cast<uint32_t>(LoadLE(p, 4))));
    }
  }
  *data = std::move(tmp);
  *rows = r;
  *cols = c;
  return true;
}

}  // namespace lps::bench
