// primereach slurm curate — one command for a sharded curation on a Slurm cluster (or, with
// --local J, as local processes): writes an sbatch array script (one task per shard, --requeue)
// and a merge script that depends on it (afterok), submits both, follows them with squeue (sacct
// needs slurmdbd, which small clusters lack), resubmits only the shards that failed (up to
// --retries times), and prints Table 1 once the dataset is complete.
// Whether a shard is done is read from its folder (every unit complete for this binary and these
// options), not only from Slurm's state, so a task that "completed" without finishing is redone.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

#include "app/cli.hpp"
#include "app/curation_graph.hpp"
#include "graphs/shards.hpp"
#include "nodes/mixed_reader.hpp"
#include "nodes/node.hpp"

namespace fs = std::filesystem;

namespace pr::cli {

int merge_shards(const std::vector<std::string>& shard_dirs, const std::string& out);  // app/shard_cmds.cpp

namespace {

struct SlurmArgs {
  CurateOptions o;
  int shards = 0, retries = 2, local = 0;
  std::string partition, time, work;
  std::vector<std::string> sbatch_args;
  bool print_script = false;
  double poll_s = 2;
};

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

/// stdout of a shell command, and its exit status.
std::pair<int, std::string> capture(const std::string& cmd) {
  std::string out;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return {-1, "popen failed"};
  char buf[4096];
  while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  const int st = ::pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}

std::string self_path() { return fs::read_symlink("/proc/self/exe").string(); }

/// The curate command of shard $1 (the array index), with every option that makes the units.
std::string curate_command(const SlurmArgs& a, const std::string& shard_expr, const std::string& out_expr) {
  const CurateOptions& o = a.o;
  std::string cmd = quote(self_path()) + " curate";
  if (!o.format.empty()) cmd += " --format " + o.format;
  for (const auto& entry : o.paths) {
    const auto [format, path] = split_format_prefix(entry);
    cmd += " " + quote((format.empty() ? "" : format + ":") + fs::absolute(path).string());
  }
  cmd += fmt::format(" --window {} --near-miss {} --min-movement {} --split-seed {}", o.window_s, o.near_miss_m,
                     o.min_movement_m, o.split_seed);
  if (o.hand_threshold_m >= 0) cmd += fmt::format(" --hand-threshold {}", o.hand_threshold_m);
  if (!o.gaze.empty()) cmd += " --gaze " + quote(o.gaze);
  return cmd + " --shard " + shard_expr + " --out " + out_expr;
}

bool shard_complete(const fs::path& shard) {
  std::ifstream in(shard / "shard.json");
  if (!in) return false;
  const auto s = nlohmann::json::parse(in, nullptr, false);
  if (s.is_discarded()) return false;
  for (const auto& r : s.at("manifest")) {
    if (r.at("shard") != s.at("shard")) continue;
    std::ifstream u(shard / "units" / unit_name(r.at("dataset"), r.at("recording")) / "unit.json");
    const auto uj = nlohmann::json::parse(u, nullptr, false);
    if (uj.is_discarded() || uj.value("binary_sha256", "") != s.at("binary_sha256") ||
        uj.value("options", "") != s.at("options"))
      return false;
  }
  return true;
}

void print_table(const std::string& dataset) {
  std::ifstream in(fs::path(dataset) / "stats.json");
  const auto j = nlohmann::json::parse(in, nullptr, false);
  if (j.is_discarded()) return;
  std::cout << "| Dataset | #P&R seq. | train/test | Sequence duration (s) | Prime gap (s) | Body movement (m) | Hand "
               "movement (m) | no motion | discarded |\n|---|---|---|---|---|---|---|---|---|\n";
  auto cell = [](const nlohmann::json& m) {
    return m.at("n").get<int>() ? fmt::format("{:.2f} ± {:.2f}", m.at("mean").get<double>(), m.at("std").get<double>())
                                : std::string("--");
  };
  std::vector<std::string> order;  // the datasets, then "all", as curate prints them
  for (const auto& [ds, d] : j.at("datasets").items())
    if (ds != "all") order.push_back(ds);
  order.push_back("all");
  for (const auto& ds : order) {
    if (!j.at("datasets").contains(ds)) continue;
    const auto& d = j.at("datasets").at(ds);
    std::cout << fmt::format("| {} | {} | {}/{} | {} | {} | {} | {} | {} | {} |\n", ds, d.at("sequences").get<int>(),
                             d.at("train").get<int>(), d.at("test").get<int>(), cell(d.at("duration_s")),
                             cell(d.at("prime_gap_s")), cell(d.at("body_movement_m")), cell(d.at("hand_movement_m")),
                             d.at("no_motion").get<int>(), d.at("discarded").get<int>());
  }
}

int run_local(const SlurmArgs& a, const fs::path& work) {
  // The same shards as local processes, J at a time; a failed shard is run again up to --retries.
  std::vector<int> todo;
  for (int i = 0; i < a.shards; ++i) todo.push_back(i);
  std::map<pid_t, int> running;
  std::map<int, int> tries;
  std::size_t next = 0;
  while (next < todo.size() || !running.empty()) {
    while (next < todo.size() && static_cast<int>(running.size()) < a.local) {
      const int i = todo[next++];
      const std::string cmd = "exec " + curate_command(a, fmt::format("{}/{}", i, a.shards), quote((work / "shards" / std::to_string(i)).string())) +
                              " >>" + quote((work / "logs" / fmt::format("shard-{}.log", i)).string()) + " 2>&1";
      const pid_t pid = ::fork();
      if (pid == 0) {
        ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
        ::_exit(127);
      }
      running[pid] = i;
      ++tries[i];
    }
    int st = 0;
    const pid_t pid = ::wait(&st);
    if (pid < 0) break;
    const int i = running[pid];
    running.erase(pid);
    const bool ok = WIFEXITED(st) && WEXITSTATUS(st) == 0 && shard_complete(work / "shards" / std::to_string(i));
    spdlog::info("slurm --local: shard {}/{} {}", i, a.shards, ok ? "done" : "failed");
    if (!ok) {
      if (tries[i] > a.retries) {
        spdlog::error("slurm --local: shard {} failed {} times; see {}", i, tries[i], (work / "logs").string());
        return kSoftware;
      }
      todo.push_back(i);
    }
  }
  std::vector<std::string> dirs;
  for (int i = 0; i < a.shards; ++i) dirs.push_back((work / "shards" / std::to_string(i)).string());
  const int rc = merge_shards(dirs, a.o.out);
  if (rc == kOk) print_table(a.o.out);
  return rc;
}

int run_slurm(const SlurmArgs& a, const fs::path& work, const fs::path& array_script, const fs::path& merge_script) {
  auto submit = [&](const std::string& args) -> std::string {
    auto [rc, out] = capture("sbatch --parsable " + args);
    while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
    if (rc != 0) throw std::runtime_error("sbatch " + args + ": " + out);
    return out.substr(0, out.find(';'));
  };
  const std::string array_job = submit(quote(array_script.string()));
  std::string merge_job = submit("--dependency=afterok:" + array_job + " " + quote(merge_script.string()));
  spdlog::info("slurm: array job {} ({} shards), merge job {} after it", array_job, a.shards, merge_job);
  std::map<int, std::string> task_of;  // shard → its current array task "JOB_I"
  std::map<int, int> tries;
  for (int i = 0; i < a.shards; ++i) {
    task_of[i] = fmt::format("{}_{}", array_job, i);
    tries[i] = 1;
  }
  bool resubmitted = false;
  std::string last_line;
  auto states = [&](const std::string& jobs) {
    std::map<std::string, std::string> m;
    auto [rc, out] = capture("squeue -h -t all -r -j " + jobs + " -o '%i %T'");
    std::istringstream in(out);
    std::string id, st;
    while (in >> id >> st) m[id] = st;
    return m;
  };
  for (;;) {
    std::set<std::string> jobs;
    for (const auto& [i, t] : task_of) jobs.insert(t.substr(0, t.find('_')));
    std::string list;
    for (const auto& j : jobs) list += (list.empty() ? "" : ",") + j;
    auto st = states(list);
    int done = 0, running = 0, pending = 0, failed = 0;
    for (auto& [i, task] : task_of) {
      const std::string s = st.count(task) ? st[task] : "UNKNOWN";
      const bool complete = shard_complete(work / "shards" / std::to_string(i));
      if (s == "COMPLETED" && complete) ++done;
      else if (s == "RUNNING" || s == "COMPLETING") ++running;
      else if (s == "PENDING" || s == "CONFIGURING" || s == "REQUEUED") ++pending;
      else if (s == "UNKNOWN") ++pending;  // not listed yet
      else {
        // Ended without a complete shard (FAILED, CANCELLED, TIMEOUT, NODE_FAIL, OUT_OF_MEMORY, ...).
        if (tries[i] > a.retries) {
          spdlog::error("slurm: shard {} ended {} {} times; giving up (logs in {})", i, s, tries[i], (work / "logs").string());
          capture("scancel " + merge_job);
          return kSoftware;
        }
        const std::string job = submit(fmt::format("--array={} {}", i, quote(array_script.string())));
        spdlog::warn("slurm: shard {} ended {}; resubmitted as {}_{} (try {}); it redoes only its unfinished units", i, s,
                     job, i, tries[i] + 1);
        task = fmt::format("{}_{}", job, i);
        ++tries[i];
        ++failed;
        resubmitted = true;
      }
    }
    const std::string line = fmt::format("slurm: {} shards: {} done, {} running, {} pending, {} resubmitted", a.shards,
                                         done, running, pending, failed);
    if (line != last_line) spdlog::info("{}", line);
    last_line = line;
    if (done == a.shards) break;
    std::this_thread::sleep_for(std::chrono::duration<double>(a.poll_s));
  }
  if (resubmitted) {
    // The first merge job waits on an array that failed (DependencyNeverSatisfied): replace it.
    capture("scancel " + merge_job);
    merge_job = submit(quote(merge_script.string()));
    spdlog::info("slurm: merge job {} (the first one's dependency failed with the resubmitted shards)", merge_job);
  }
  for (;;) {
    auto st = states(merge_job);
    const std::string s = st.count(merge_job) ? st[merge_job] : "UNKNOWN";
    if (s == "COMPLETED") break;
    if (s != "PENDING" && s != "RUNNING" && s != "COMPLETING" && s != "CONFIGURING" && s != "UNKNOWN") {
      spdlog::error("slurm: merge job {} ended {}; see {}", merge_job, s, (work / "logs" / "merge.log").string());
      return kSoftware;
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(a.poll_s));
  }
  if (!fs::exists(fs::path(a.o.out) / "index.json")) {
    spdlog::error("slurm: the merge job completed but {} has no index.json; see {}", a.o.out,
                  (work / "logs" / "merge.log").string());
    return kSoftware;
  }
  spdlog::info("slurm: dataset complete in {}", a.o.out);
  print_table(a.o.out);
  return kOk;
}

int slurm_curate(SlurmArgs a) {
  if (a.o.paths.empty() || a.o.out.empty()) throw ConfigError("slurm curate: recording paths and --out are required");
  if (a.shards < 1) throw ConfigError("slurm curate: --shards must be at least 1");
  a.o.out = fs::absolute(a.o.out).string();
  const fs::path work = a.work.empty() ? fs::path(a.o.out + ".work") : fs::absolute(a.work);
  fs::create_directories(work / "logs");
  fs::create_directories(work / "shards");
  const fs::path array_script = work / "curate-array.sbatch", merge_script = work / "merge.sbatch";
  std::string head = "#!/bin/bash\n";
  if (!a.partition.empty()) head += "#SBATCH --partition=" + a.partition + "\n";
  if (!a.time.empty()) head += "#SBATCH --time=" + a.time + "\n";
  for (const auto& x : a.sbatch_args) head += "#SBATCH " + x + "\n";
  {
    std::ofstream s(array_script);
    s << head << "#SBATCH --job-name=pr-curate\n#SBATCH --array=0-" << a.shards - 1 << "\n#SBATCH --requeue\n"
      << "#SBATCH --cpus-per-task=1\n#SBATCH --output=" << (work / "logs" / "shard-%a.log").string() << "\n"
      << "#SBATCH --open-mode=append\n"
      << "# One shard per array task; a rerun skips the units already complete.\n"
      << "exec " << curate_command(a, "${SLURM_ARRAY_TASK_ID}/" + std::to_string(a.shards),
                                   quote((work / "shards").string()) + "/${SLURM_ARRAY_TASK_ID}")
      << " --threads 1\n";
  }
  {
    std::string dirs;
    for (int i = 0; i < a.shards; ++i) dirs += " " + quote((work / "shards" / std::to_string(i)).string());
    std::ofstream s(merge_script);
    s << head << "#SBATCH --job-name=pr-merge\n#SBATCH --output=" << (work / "logs" / "merge.log").string() << "\n"
      << "exec " << quote(self_path()) << " merge" << dirs << " --out " << quote(a.o.out) << "\n";
  }
  fs::permissions(array_script, fs::perms::owner_exec, fs::perm_options::add);
  fs::permissions(merge_script, fs::perms::owner_exec, fs::perm_options::add);
  if (a.print_script) {
    std::cout << array_script.string() << "\n" << merge_script.string() << "\n"
              << "submit: jid=$(sbatch --parsable " << array_script.string() << ") && sbatch --dependency=afterok:$jid "
              << merge_script.string() << "\n";
    return kOk;
  }
  if (a.local > 0) return run_local(a, work);
  if (capture("command -v sbatch").first != 0)
    throw ConfigError("slurm curate: no sbatch on this machine; use --local J to run the shards as local processes");
  return run_slurm(a, work, array_script, merge_script);
}

}  // namespace

void add_slurm(CLI::App& app, int& rc) {
  auto* slurm = app.add_subcommand("slurm", "run a sharded curation on a Slurm cluster (or locally with --local J)");
  slurm->require_subcommand(1);
  auto* cmd = slurm->add_subcommand("curate", "shards as an sbatch array, merge after it, failed shards resubmitted");
  auto a = std::make_shared<SlurmArgs>();
  cmd->add_option("--format", a->o.format, "adt | hot3d | mps | hdepic | bvh (paths may say FORMAT:PATH instead)")
      ->check(CLI::IsMember({"adt", "hot3d", "mps", "hdepic", "bvh"}));
  cmd->add_option("paths", a->o.paths, "recording folders / files; FORMAT:PATH mixes formats")->required();
  cmd->add_option("--out", a->o.out, "dataset folder to write")->required();
  cmd->add_option("--shards", a->shards, "number of shards (array tasks)")->required()->check(CLI::PositiveNumber);
  cmd->add_option("--partition", a->partition, "Slurm partition");
  cmd->add_option("--time", a->time, "Slurm time limit per task (e.g. 1:00:00)");
  cmd->add_option("--retries", a->retries, "resubmissions of a failed shard")->capture_default_str();
  cmd->add_option("--sbatch-arg", a->sbatch_args, "extra #SBATCH line (repeatable), e.g. --sbatch-arg=--mem=4G");
  cmd->add_option("--work", a->work, "scripts, logs and shard folders (default OUT.work)");
  cmd->add_flag("--print-script", a->print_script, "write the sbatch scripts and print them; submit nothing");
  cmd->add_option("--local", a->local, "no Slurm: run the shards as J local processes at a time");
  cmd->add_option("--poll-s", a->poll_s, "how often squeue is asked")->capture_default_str();
  cmd->add_option("--window", a->o.window_s, "prime window w in seconds")->capture_default_str();
  cmd->add_option("--near-miss", a->o.near_miss_m, "near-miss threshold in metres")->capture_default_str();
  cmd->add_option("--min-movement", a->o.min_movement_m, "movement filter in metres")->capture_default_str();
  cmd->add_option("--split-seed", a->o.split_seed, "seed of the 70/30 recording split")->capture_default_str();
  cmd->add_option("--hand-threshold", a->o.hand_threshold_m, "in-hand distance (default: 0.15 m)");
  cmd->add_option("--gaze", a->o.gaze, "gaze file inside an MPS/ADT folder");
  cmd->callback([a, &rc] {
    try {
      rc = slurm_curate(*a);
    } catch (const ConfigError& e) {
      spdlog::error("{}", e.what());
      rc = kUsage;
    } catch (const std::exception& e) {
      spdlog::error("slurm curate: {}", e.what());
      rc = kSoftware;
    }
  });
}

}  // namespace pr::cli
