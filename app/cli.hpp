#pragma once
// Subcommands of the primereach tool. Each returns a process exit code:
// 0 ok, 64 usage or configuration error, 65 unusable input, 70 a fatal error during the run.
#include <CLI/CLI.hpp>
#include <functional>
#include <string>

#include "graphs/graph_spec.hpp"

namespace pr::sim {
struct ScenarioOptions;
}

namespace pr::cli {

inline constexpr int kOk = 0, kUsage = 64, kDataErr = 65, kSoftware = 70;

/// Runs a command's body and turns what it throws into the exit code, logged as "what: message":
/// ConfigError and std::invalid_argument 64, DataError 65, anything else 70.
int report_errors(const std::string& what, const std::function<int()>& body);

/// A link node's CURVE parameters from a command's options (nodes/io/link_security.hpp): this end's
/// key pair, its peers (`peers_param`: "curve_allow" on a receiving end, "curve_server" on a
/// sending end) and `insecure`; options left empty are not set.
inline void set_link_security(Params& p, const std::string& key, const char* peers_param, const std::string& peers,
                              bool insecure) {
  if (!key.empty()) p.set("curve_key", key);
  if (!peers.empty()) p.set(peers_param, peers);
  if (insecure) p.set("insecure", "true");
}

/// The data path: --data, else $PRIMEREACH_DATA, else ../shared/data.
std::string default_data_dir();

/// `--print-graph` (the graph line) / `--print-graph=dot` (its Graphviz dot) on curate, run, live
/// (app/run_cmd.cpp). `how` is empty when the flag is not given.
CLI::Option* add_print_graph(CLI::App* cmd, std::string& how);
/// Prints the graph as `how` says ("line" or "dot"); throws ConfigError for anything else.
void print_graph(const GraphSpec& spec, const std::string& how);

void add_curate(CLI::App& app, int& rc);
void add_run(CLI::App& app, int& rc);
void add_nodes(CLI::App& app, int& rc);
void add_graph(CLI::App& app, int& rc);  // graph --dot LINE | -f FILE [--svg OUT] (app/graph_cmd.cpp)
void add_scenario(CLI::App& app, int& rc);
/// The situations of real recordings a generated one can have (--hover, --regrasp, --early-glance,
/// --shelves), into `o`: scenario's options, and corpus's for each of its recordings.
void add_recording_situations(CLI::App* cmd, sim::ScenarioOptions& o);
void add_demo(CLI::App& app, int& rc);
void add_bench(CLI::App& app, int& rc);
void add_bench_live(CLI::App& bench, int& rc);    // bench live (app/bench_live.cpp)
void add_bench_shards(CLI::App& bench, int& rc);  // bench shards (app/bench_shards.cpp)
void add_doctor(CLI::App& app, int& rc);
void add_motion_commands(CLI::App& app, int& rc);
void add_evaluate(CLI::App& app, int& rc);
void add_replay(CLI::App& app, int& rc);
void add_live(CLI::App& app, int& rc);
void add_shard_commands(CLI::App& app, int& rc);  // shards, merge (app/shard_cmds.cpp)
void add_view(CLI::App& app, int& rc);    // view DATASET --out PAGE.html (app/view_cmd.cpp)
void add_render(CLI::App& app, int& rc);  // render DATASET --id ID --out FILE (app/render_cmd.cpp)
void add_corpus(CLI::App& app, int& rc);          // corpus --out DIR (app/corpus_cmd.cpp)
void add_keys(CLI::App& app, int& rc);            // keys generate DIR (app/keys_cmd.cpp)
void add_slurm(CLI::App& app, int& rc);           // slurm curate (app/slurm_cmd.cpp)  // also in primereach-model (with --checkpoint)

/// A prediction folder for evaluate_dataset: <id>.npy files, the method's name and table block.
struct Prediction {
  std::string dir, method, condition;
};
/// `primereach evaluate --dataset D --out OUT --split S [--pred P --method M --condition C]...`
/// (ground truth, Static and the predictions); prints the table.
int evaluate_dataset(const std::string& dataset, const std::string& out, const std::string& split,
                     const std::vector<Prediction>& predictions = {});

/// Runs primereach-model (beside this binary) with `args` and waits; returns its exit code.
int run_model_command(const std::vector<std::string>& args);

}  // namespace pr::cli
