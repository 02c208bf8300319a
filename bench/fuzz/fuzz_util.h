// Shared bits of the harnesses: a fatal check that libFuzzer reports as a
// crash (with the input saved), and the reference configuration.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <string>

#define LPS_FUZZ_CHECK(cond, ...)                                                 \
  do {                                                                            \
    if (!(cond)) {                                                                \
      std::fprintf(stderr, "LPS_FUZZ_CHECK failed at %s:%d: %s: ", __FILE__, __LINE__, #cond); \
      std::fprintf(stderr, __VA_ARGS__);                                          \
      std::fprintf(stderr, "\n");                                                 \
      std::abort();                                                               \
    }                                                                             \
  } while (0)

namespace lps::fuzz {

// config/lps.yaml of the source tree ($LPS_FUZZ_CONFIG overrides).
inline std::string ReferenceConfigPath() {
  if (const char* e = std::getenv("LPS_FUZZ_CONFIG"); e && *e) return e;
  return std::string(LPS_SOURCE_DIR) + "/config/lps.yaml";
}

}  // namespace lps::fuzz
