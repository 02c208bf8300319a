#include <lps/status.h>

namespace lps {

namespace {
constexpr struct {
  SolveStatus s;
  const char* name;
} kNames[] = {
    {SolveStatus::OK, "OK"},
    {SolveStatus::INSUFFICIENT_RECEIVERS, "INSUFFICIENT_RECEIVERS"},
    {SolveStatus::DEGENERATE_GEOMETRY, "DEGENERATE_GEOMETRY"},
    {SolveStatus::NOT_CONVERGED, "NOT_CONVERGED"},
    {SolveStatus::INVALID_INPUT, "INVALID_INPUT"},
    {SolveStatus::AMBIGUOUS, "AMBIGUOUS"},
    {SolveStatus::HIGH_RESIDUAL, "HIGH_RESIDUAL"},
    {SolveStatus::INTERNAL_ERROR, "INTERNAL_ERROR"},
};
}  // namespace

const char* ToString(SolveStatus s) {
  for (const auto& e : kNames)
    if (e.s == s) return e.name;
  return "UNKNOWN";
}

bool FromString(const std::string& name, SolveStatus* s) {
  for (const auto& e : kNames)
    if (name == e.name) {
      *s = e.s;
      return true;
    }
  return false;
}

}  // namespace lps
