// primereach shards | curate --shard I/N | merge — curation as work units over machines
// (graphs/shards.hpp): a shard curates its recordings one unit at a time, each written atomically
// and skipped when already complete for the same binary and options; merge joins the shards into
// the dataset one `curate` of every recording gives, byte for byte.
#include <chrono>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "app/curation_graph.hpp"
#include "app/run_cmd.hpp"
#include "graphs/graph_spec.hpp"
#include "graphs/shards.hpp"
#include "nodes/dataset_writer.hpp"
#include "nodes/io/atomic_file.hpp"
#include "nodes/io/csv.hpp"
#include "nodes/mixed_reader.hpp"
#include "nodes/pipeline.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr::cli {

namespace {

/// The options a unit was made with: the curation graph with the paths and the output left out
/// (only their formats stay, sorted: they choose the graph).
std::string options_line(CurateOptions o) {
  std::set<std::string> formats;
  for (const auto& p : o.paths) {
    const std::string f = split_format_prefix(p).first;
    formats.insert(f.empty() ? o.format : f);
  }
  o.paths.clear();
  for (const auto& f : formats) o.paths.push_back(f + ":PATHS");
  o.out = "OUT";
  return curation_graph(o).to_line();
}

json read_json(const fs::path& p) {
  std::ifstream in(p);
  if (!in) throw DataError(p.string(), "cannot read");
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw DataError(p.string(), e.what());
  }
}

/// Which recordings the shards hold: the manifest's, or the stable hash of each id.
std::vector<RecordingRef> assignment(const CurateOptions& o, const std::string& manifest, int shards) {
  const NodeSpec reader = curation_graph(o).nodes.front();
  auto recs = list_recordings(reader.type, reader.params, shards);
  if (manifest.empty()) return recs;
  int n = 0;
  auto listed = read_manifest(manifest, n);
  if (n != shards) throw ConfigError(fmt::format("{} is a manifest for {} shards, not {}", manifest, n, shards));
  std::map<std::string, int> shard_by_id;
  for (const auto& r : listed) shard_by_id[r.recording] = r.shard;
  for (auto& r : recs) {
    auto it = shard_by_id.find(r.recording);
    if (it == shard_by_id.end())
      throw ConfigError(fmt::format("{}: recording {} ({}) is not in the manifest", manifest, r.recording, r.source));
    r.shard = it->second;
  }
  return recs;
}

}  // namespace

int curate_shard(const CurateOptions& o, const std::string& shard_text, const std::string& manifest,
                 const RunOptions& run) {
  if (o.out.empty()) throw ConfigError("curate --shard: --out SHARD_DIR is required");
  if (!o.eval_out.empty() || !o.gaze_out.empty() || !o.send.empty() || !o.receive.empty())
    throw ConfigError("curate --shard: --eval, --gaze-out, --send and --receive do not apply to shards");
  const auto [index, shards] = parse_shard(shard_text);
  const auto recs = assignment(o, manifest, shards);
  const std::string options = options_line(o), binary = binary_sha256();
  const fs::path dir(o.out), units = dir / "units";
  fs::create_directories(units);
  // What a killed run left half-made: staging folders (the units themselves are renamed whole).
  for (const auto& e : fs::directory_iterator(units))
    if (e.path().filename().string().find(".partial-") != std::string::npos) {
      spdlog::info("shard {}: removing {} (left by a run that did not finish)", shard_text, e.path().string());
      fs::remove_all(e.path());
    }
  json manifest_j = json::array();
  for (const auto& r : recs)
    manifest_j.push_back({{"dataset", r.dataset}, {"recording", r.recording}, {"source", r.source}, {"shard", r.shard}});
  const json shard_doc = {{"shard", index},          {"shards", shards},         {"binary_sha256", binary},
                          {"options", options},      {"manifest", manifest_j}};
  write_file_atomic((dir / "shard.json").string(), shard_doc.dump(1) + "\n");

  int mine = 0, skipped = 0, done = 0, rc = kOk;
  for (const auto& r : recs) mine += r.shard == index;
  spdlog::info("shard {}: {} of {} recordings", shard_text, mine, recs.size());
  for (const auto& r : recs) {
    if (r.shard != index) continue;
    const fs::path unit = units / unit_name(r.dataset, r.recording);
    const fs::path marker = unit / "unit.json";
    if (fs::exists(marker)) {
      const json u = read_json(marker);
      if (u.value("binary_sha256", "") == binary && u.value("options", "") == options) {
        ++skipped;
        spdlog::info("shard {}: {} already complete (same binary and options); skipped", shard_text, r.recording);
        continue;
      }
      spdlog::info("shard {}: {} was made by another binary or with other options; curated again", shard_text,
                   r.recording);
    }
    CurateOptions unit_o = o;
    unit_o.out = unit.string();
    GraphSpec g = curation_graph(unit_o);
    for (auto& n : g.nodes)
      if (n.type == "dataset_writer") {
        n.params.set("feature_stats", "true");
        n.params.set("print", "false");
      }
    RunOptions ro = run;
    ro.only_recordings = {r.recording};
    ro.progress_interval_s = 0;
    const auto t0 = std::chrono::steady_clock::now();
    const int unit_rc = run_spec(g, ro);
    if (unit_rc != kOk) {
      spdlog::error("shard {}: {} failed (exit {}); the other units go on", shard_text, r.recording, unit_rc);
      rc = std::max(rc, unit_rc);
      continue;
    }
    const json index_j = read_json(unit / "index.json");
    const json u = {{"dataset", r.dataset},          {"recording", r.recording},
                    {"source", r.source},            {"binary_sha256", binary},
                    {"options", options},            {"sequences", index_j.at("sequences").size()},
                    {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()}};
    write_file_atomic(marker.string(), u.dump(1) + "\n");  // last: the unit is complete
    ++done;
    spdlog::info("shard {}: {} curated ({} sequences)", shard_text, r.recording, index_j.at("sequences").size());
  }
  spdlog::info("shard {}: {} curated, {} already complete, of {}", shard_text, done, skipped, mine);
  return rc;
}

int merge_shards(const std::vector<std::string>& shard_dirs, const std::string& out) {
  // Every check first: nothing is written unless the shards make one whole dataset.
  json first;
  std::string first_dir;
  std::map<std::pair<std::string, std::string>, std::string> unit_of;  // (dataset, recording) → unit folder
  std::map<std::pair<std::string, std::string>, std::string> shard_of_unit;
  std::vector<std::string> problems;
  for (const auto& d : shard_dirs) {
    json s;
    try {
      s = read_json(fs::path(d) / "shard.json");
    } catch (const DataError& e) {
      problems.push_back(fmt::format("{} is not a shard folder ({})", d, e.what()));
      continue;
    }
    if (first.is_null()) {
      first = s;
      first_dir = d;
    } else {
      if (s.at("binary_sha256") != first.at("binary_sha256"))
        problems.push_back(fmt::format("shard {} was made by another binary than {}", d, first_dir));
      if (s.at("options") != first.at("options"))
        problems.push_back(fmt::format("shard {} was made with other options than {}:\n  {}\n  {}", d, first_dir,
                                       s.at("options").get<std::string>(), first.at("options").get<std::string>()));
      if (s.at("shards") != first.at("shards") || s.at("manifest") != first.at("manifest"))
        problems.push_back(fmt::format("shard {} belongs to another sharding (shards, manifest) than {}", d, first_dir));
    }
    const fs::path units = fs::path(d) / "units";
    if (!fs::is_directory(units)) continue;
    for (const auto& e : fs::directory_iterator(units)) {
      const fs::path marker = e.path() / "unit.json";
      if (!fs::exists(marker)) continue;  // unfinished: it counts as missing below
      const json u = read_json(marker);
      const auto key = std::make_pair(u.at("dataset").get<std::string>(), u.at("recording").get<std::string>());
      if (u.at("binary_sha256") != s.at("binary_sha256") || u.at("options") != s.at("options"))
        problems.push_back(fmt::format("recording {} in {} was made with another binary or options than its shard",
                                       key.second, d));
      if (unit_of.count(key))
        problems.push_back(fmt::format("recording {} is in two shards: {} and {}", key.second, shard_of_unit[key], d));
      unit_of[key] = e.path().string();
      shard_of_unit[key] = d;
    }
  }
  if (first.is_null()) problems.push_back("no shard folder given");
  else
    for (const auto& r : first.at("manifest")) {
      const auto key = std::make_pair(r.at("dataset").get<std::string>(), r.at("recording").get<std::string>());
      if (!unit_of.count(key))
        problems.push_back(fmt::format("recording {} (shard {} of {}) is missing: its shard folder was not given or "
                                       "did not finish it",
                                       key.second, r.at("shard").get<int>(), first.at("shards").get<int>()));
    }
  if (!problems.empty()) {
    for (const auto& p : problems) spdlog::error("merge: {}", p);
    spdlog::error("merge: {} problem(s); nothing written", problems.size());
    return kDataErr;
  }
  // The dataset writer of the shards' curate, fed the units in (dataset, recording) order.
  GraphSpec options = parse_graph_line(first.at("options").get<std::string>());
  Params wp;
  for (const auto& n : options.nodes)
    if (n.type == "dataset_writer") wp = n.params;
  wp.set("out", out);
  DatasetWriter writer(wp);
  const auto t0 = std::chrono::steady_clock::now();
  for (const auto& [key, unit] : unit_of) writer.merge_unit(unit);
  StampingEmitter sink([](Envelope) {});
  writer.finish(sink);
  spdlog::info("merge: {} recordings from {} shards into {} in {:.2f} s", unit_of.size(), shard_dirs.size(), out,
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return kOk;
}

void add_shard_commands(CLI::App& app, int& rc) {
  auto* shards = app.add_subcommand("shards", "which shard curates which recording (the manifest, as JSON)");
  auto o = std::make_shared<CurateOptions>();
  auto n = std::make_shared<int>(1);
  auto out = std::make_shared<std::string>();
  shards->add_option("--format", o->format, "adt | hot3d | mps | hdepic | bvh (paths may say FORMAT:PATH instead)")
      ->check(CLI::IsMember({"adt", "hot3d", "mps", "hdepic", "bvh"}));
  shards->add_option("paths", o->paths, "recording folders / files")->required();
  shards->add_option("--shards", *n, "number of shards")->required()->check(CLI::PositiveNumber);
  shards->add_option("--out", *out, "write the manifest here (default: stdout); curate --manifest reads it");
  shards->callback([o, n, out, &rc] {
    try {
      o->out = "unused";
      const NodeSpec reader = curation_graph(*o).nodes.front();
      const std::string text = manifest_json(list_recordings(reader.type, reader.params, *n), *n);
      if (out->empty()) std::cout << text;
      else write_file_atomic(*out, text);
      rc = kOk;
    } catch (const ConfigError& e) {
      spdlog::error("{}", e.what());
      rc = kUsage;
    }
  });

  auto* merge = app.add_subcommand("merge", "join shard folders into the dataset one curate of all recordings gives");
  auto dirs = std::make_shared<std::vector<std::string>>();
  auto mout = std::make_shared<std::string>();
  merge->add_option("shards", *dirs, "shard folders (curate --shard I/N --out SHARD_DIR)")->required();
  merge->add_option("--out", *mout, "dataset folder to write")->required();
  merge->callback([dirs, mout, &rc] {
    try {
      rc = merge_shards(*dirs, *mout);
    } catch (const ConfigError& e) {
      spdlog::error("merge: {}", e.what());
      rc = kUsage;
    } catch (const std::exception& e) {
      spdlog::error("merge: {}", e.what());
      rc = kDataErr;
    }
  });
}

}  // namespace pr::cli
