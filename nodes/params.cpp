#include "nodes/params.hpp"

#include <charconv>
#include <cmath>
#include <fmt/format.h>

#include "nodes/node.hpp"

namespace pr {

std::string Params::str(const std::string& k, const std::string& def) const {
  used_.insert(k);
  auto it = kv_.find(k);
  return it == kv_.end() ? def : it->second;
}

double Params::real(const std::string& k, double def) const {
  if (!has(k)) { used_.insert(k); return def; }
  std::string v = str(k);
  double out = 0;
  auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), out);
  if (ec != std::errc() || p != v.data() + v.size() || !std::isfinite(out))
    throw ConfigError(fmt::format("parameter {}={}: not a finite number", k, v));
  return out;
}

long long Params::integer(const std::string& k, long long def) const {
  if (!has(k)) { used_.insert(k); return def; }
  std::string v = str(k);
  long long out = 0;
  auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), out);
  if (ec != std::errc() || p != v.data() + v.size())
    throw ConfigError(fmt::format("parameter {}={}: not an integer", k, v));
  return out;
}

bool Params::flag(const std::string& k, bool def) const {
  if (!has(k)) { used_.insert(k); return def; }
  std::string v = str(k);
  if (v == "1" || v == "true" || v == "yes" || v == "on") return true;
  if (v == "0" || v == "false" || v == "no" || v == "off") return false;
  throw ConfigError(fmt::format("parameter {}={}: expected true or false", k, v));
}

std::vector<std::string> Params::list(const std::string& k) const {
  std::vector<std::string> out;
  std::string v = str(k);
  std::size_t start = 0;
  while (start <= v.size() && !v.empty()) {
    auto comma = v.find(',', start);
    if (comma == std::string::npos) comma = v.size();
    if (comma > start) out.push_back(v.substr(start, comma - start));
    start = comma + 1;
  }
  return out;
}

std::string Params::required(const std::string& k) const {
  if (!has(k)) throw ConfigError(fmt::format("missing required parameter '{}'", k));
  return str(k);
}

void Params::check_all_used(const std::string& node) const {
  for (const auto& [k, v] : kv_)
    if (!used_.count(k)) throw ConfigError(fmt::format("{}: unknown parameter '{}'", node, k));
}

}  // namespace pr
