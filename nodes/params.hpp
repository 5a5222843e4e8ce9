#pragma once
// Node parameters from a graph line (`prime_detector window_s=10`) or a command line.
#include <map>
#include <set>
#include <string>
#include <vector>

namespace pr {

class Params {
 public:
  Params() = default;
  explicit Params(std::map<std::string, std::string> kv) : kv_(std::move(kv)) {}

  void set(const std::string& k, const std::string& v) { kv_[k] = v; }
  bool has(const std::string& k) const { return kv_.count(k) > 0; }

  std::string str(const std::string& k, const std::string& def = {}) const;
  double real(const std::string& k, double def) const;
  long long integer(const std::string& k, long long def) const;
  bool flag(const std::string& k, bool def) const;
  /// Comma-separated list.
  std::vector<std::string> list(const std::string& k) const;
  std::string required(const std::string& k) const;

  /// Throws ConfigError naming `node` if a parameter was given that nothing read.
  void check_all_used(const std::string& node) const;
  const std::map<std::string, std::string>& values() const { return kv_; }

 private:
  std::map<std::string, std::string> kv_;
  mutable std::set<std::string> used_;
};

}  // namespace pr
