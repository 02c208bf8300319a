// Solver options as they come from the configuration: a flat map of
// key -> scalar text. Each plugin reads the keys it knows into its own typed
// Options struct (with defaults and IsValid), and unknown keys are an error
// naming the key and the solver.
#pragma once

#include <map>
#include <set>
#include <string>
#include <vector>

namespace lps {

class SolverOptions {
 public:
  SolverOptions() = default;
  explicit SolverOptions(std::string solver, std::string where = "") : solver_(std::move(solver)), where_(std::move(where)) {}

  void Set(const std::string& key, const std::string& value) { values_[key] = value; }
  bool Has(const std::string& key) const { return values_.count(key) > 0; }
  const std::map<std::string, std::string>& values() const { return values_; }
  const std::string& solver() const { return solver_; }
  const std::string& where() const { return where_; }  // e.g. "config/lps.yaml:31" for messages
  void set_where(std::string w) { where_ = std::move(w); }

  // Each getter leaves *out unchanged when the key is absent and returns
  // false with a message naming solver and key when the value does not parse.
  bool Get(const std::string& key, double* out, std::string* error) const;
  bool Get(const std::string& key, int* out, std::string* error) const;
  bool Get(const std::string& key, bool* out, std::string* error) const;
  bool Get(const std::string& key, std::string* out, std::string* error) const;
  // Like Get(string) but the value must be one of `choices`.
  bool GetChoice(const std::string& key, const std::vector<std::string>& choices, std::string* out,
                 std::string* error) const;

  // Fails naming the first key never read by a getter (an unknown option).
  bool CheckAllUsed(std::string* error) const;

  // "solver 'x' option 'k'" with the location when known.
  std::string Describe(const std::string& key) const;

 private:
  const std::string* Find(const std::string& key) const;
  std::string solver_, where_;
  std::map<std::string, std::string> values_;
  mutable std::set<std::string> used_;
};

}  // namespace lps
