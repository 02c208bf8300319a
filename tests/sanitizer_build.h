// lps::test::kSanitizerBuild: whether this test is built with AddressSanitizer
// or ThreadSanitizer (-DLPS_SANITIZE=..., GCC's and clang's predefined macros).
// A header of its own so that only the tests that use it depend on it.
#pragma once

namespace lps::test {

// Built with AddressSanitizer or ThreadSanitizer (-DLPS_SANITIZE=..., GCC's
// and clang's predefined macros): instrumented code runs several times
// slower, so the few assertions about what gets done in time (never a
// result's value) are sanitizer-aware through this, each saying why.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
inline constexpr bool kSanitizerBuild = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
inline constexpr bool kSanitizerBuild = true;
#else
inline constexpr bool kSanitizerBuild = false;
#endif
#else
inline constexpr bool kSanitizerBuild = false;
#endif

}  // namespace lps::test
