#pragma once
// Work units for distributed curation (Slurm job arrays, Kubernetes indexed jobs, plain processes):
// which recordings a shard curates, how a shard folder records what it made, and the checks a
// merge needs. The engine that runs the shards is not ours; this is what an engine cannot give:
// units that are idempotent and atomic, and a merge that is deterministic.
//
// A shard folder:
//   shard.json           {"shard": I, "shards": N, "binary_sha256", "options", "manifest": [...]}
//   units/<unit>/        one recording's curated dataset (the curate layout, with feature_stats.json)
//   units/<unit>/unit.json  written last, atomically: the unit is complete only with it, and only for
//                        the binary and options it names
// The assignment: shard = FNV-1a 64 of the recording id mod N (the same on every machine, and
// independent of the other recordings), or an explicit manifest.
#include <string>
#include <vector>

#include "nodes/params.hpp"

namespace pr {

struct RecordingRef {
  std::string dataset, recording, source;
  int shard = 0;
};

/// FNV-1a 64-bit of the recording id, mod `shards`.
int shard_of(const std::string& recording, int shards);

/// "I/N" → {I, N}; throws ConfigError unless 0 ≤ I < N.
std::pair<int, int> parse_shard(const std::string& text);

/// The recordings a reader would curate, with their shard of `shards`, sorted by (dataset,
/// recording). Throws ConfigError when two have the same id.
std::vector<RecordingRef> list_recordings(const std::string& reader, const Params& params, int shards);

/// The manifest as JSON text: {"shards": N, "recordings": [{dataset, recording, source, shard}]}.
std::string manifest_json(const std::vector<RecordingRef>& recs, int shards);
/// Reads a manifest (as manifest_json writes it; a user may edit the shards). Throws DataError
/// naming the file.
std::vector<RecordingRef> read_manifest(const std::string& path, int& shards);

/// A recording's folder name under units/: dataset__recording, characters outside
/// [A-Za-z0-9._-] as '_'.
std::string unit_name(const std::string& dataset, const std::string& recording);

/// SHA-256 (hex) of the running executable: units are redone when the binary changes.
std::string binary_sha256();

}  // namespace pr
