#include "graphs/shards.hpp"

#include <algorithm>
#include <fmt/format.h>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "graphs/registry.hpp"
#include "nodes/algo/fnv1a.hpp"
#include "nodes/eval/evaluation.hpp"
#include "nodes/io/csv.hpp"

namespace pr {

int shard_of(const std::string& recording, int shards) {
  return static_cast<int>(fnv1a64(recording) % static_cast<std::uint64_t>(shards));
}

std::pair<int, int> parse_shard(const std::string& text) {
  int i = -1, n = 0;
  char slash = 0;
  std::istringstream in(text);
  if (!(in >> i >> slash >> n) || slash != '/' || !in.eof() || n < 1 || i < 0 || i >= n)
    throw ConfigError(fmt::format("--shard {}: expected I/N with 0 <= I < N (e.g. 0/4 .. 3/4)", text));
  return {i, n};
}

std::vector<RecordingRef> list_recordings(const std::string& reader, const Params& params, int shards) {
  std::vector<RecordingRef> out;
  std::set<std::string> seen;
  for (const auto& r : Registry::instance().open(reader, params)) {
    if (!seen.insert(r.info.recording).second)
      throw ConfigError(fmt::format("recording id {} appears twice ({}); shards need unique ids", r.info.recording,
                                    r.info.source));
    out.push_back({r.info.dataset, r.info.recording, r.info.source, shard_of(r.info.recording, shards)});
  }
  std::sort(out.begin(), out.end(), [](const RecordingRef& a, const RecordingRef& b) {
    return std::tie(a.dataset, a.recording) < std::tie(b.dataset, b.recording);
  });
  return out;
}

std::string manifest_json(const std::vector<RecordingRef>& recs, int shards) {
  nlohmann::ordered_json j = {{"shards", shards}, {"recordings", nlohmann::ordered_json::array()}};
  for (const auto& r : recs)
    j["recordings"].push_back({{"dataset", r.dataset}, {"recording", r.recording}, {"source", r.source}, {"shard", r.shard}});
  return j.dump(1) + "\n";
}

std::vector<RecordingRef> read_manifest(const std::string& path, int& shards) {
  std::ifstream in(path);
  if (!in) throw DataError(path, "cannot read the manifest");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
    shards = j.at("shards").get<int>();
    std::vector<RecordingRef> out;
    for (const auto& r : j.at("recordings")) {
      RecordingRef ref{r.at("dataset").get<std::string>(), r.at("recording").get<std::string>(),
                       r.value("source", std::string()), r.at("shard").get<int>()};
      if (ref.shard < 0 || ref.shard >= shards)
        throw DataError(path, fmt::format("recording {}: shard {} is not in 0..{}", ref.recording, ref.shard, shards - 1));
      out.push_back(ref);
    }
    return out;
  } catch (const nlohmann::json::exception& e) {
    throw DataError(path, fmt::format("not a manifest ({})", e.what()));
  }
}

std::string unit_name(const std::string& dataset, const std::string& recording) {
  std::string s = dataset + "__" + recording;
  for (char& c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-')) c = '_';
  return s;
}

std::string binary_sha256() {
  static const std::string hash = [] {
    std::ifstream in("/proc/self/exe", std::ios::binary);
    std::ostringstream buf;
    buf << in.rdbuf();
    return eval::sha256_hex(buf.str());
  }();
  return hash;
}

}  // namespace pr
