#include "graphs/runner.hpp"

#include <oneapi/tbb/flow_graph.h>
#include <oneapi/tbb/global_control.h>
#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <fmt/format.h>
#include <mutex>
#include <set>
#include <optional>
#include <spdlog/spdlog.h>
#include <thread>
#include <unistd.h>
// A TSan build: gcc says __SANITIZE_THREAD__, clang only __has_feature(thread_sanitizer).
#if defined(__SANITIZE_THREAD__)
#define PR_TSAN 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define PR_TSAN 1
#endif
#endif
#if defined(PR_TSAN)
#include <sanitizer/tsan_interface.h>
#endif

#include "graphs/graph_check.hpp"
#include "graphs/registry.hpp"
#include "nodes/pipeline.hpp"
#include "nodes/readers/batch_source.hpp"
#include "nodes/readers/stream_merger.hpp"

namespace flow = tbb::flow;

namespace pr {

namespace {
struct SampleCounter {
  std::int64_t operator()(const PoseBatch& b) const { return static_cast<std::int64_t>(b.samples.size()); }
  std::int64_t operator()(const GazeSampleBatch& b) const { return static_cast<std::int64_t>(b.samples.size()); }
  std::int64_t operator()(const GazeRayBatch& b) const { return static_cast<std::int64_t>(b.samples.size()); }
  std::int64_t operator()(const ObjectStateBatch& b) const { return static_cast<std::int64_t>(b.samples.size()); }
  std::int64_t operator()(const BodyBatch& b) const { return static_cast<std::int64_t>(b.samples.size()); }
  std::int64_t operator()(const HandBatch& b) const { return static_cast<std::int64_t>(b.samples.size()); }
  std::int64_t operator()(const EventBatch& b) const { return static_cast<std::int64_t>(b.events.size()); }
  std::int64_t operator()(const ObjectInfoBatch& b) const { return static_cast<std::int64_t>(b.objects.size()); }
  template <class T>
  std::int64_t operator()(const T&) const { return 1; }
};
}  // namespace

std::int64_t sample_count(const Envelope& e) { return e.payload ? std::visit(SampleCounter{}, *e.payload) : 0; }

namespace {

// ------------------------------------------------------------------------------ bookkeeping

/// Counters shared by the graph's nodes; atomics because nodes run on several threads.
struct Counters {
  std::atomic<std::int64_t> envelopes{0}, streams_ended{0}, sequences{0}, discarded{0}, errors{0}, fatal{0};
  std::atomic<std::int64_t> read_by_type[128] = {};
  std::atomic<std::int64_t> out_by_type[128] = {};
  static int slot(MsgType t) { int v = static_cast<int>(t); return v < 100 ? v : v - 100 + 64; }
  bool dedupe = false;         // a graph with branches: tally() counts each item once
  std::set<std::string> seen;  // (only the serial tally node touches it)
};

/// What one counted item is, for a graph whose branches may deliver it more than once.
std::string tally_key(const Envelope& e) {
  const StreamId st = e.header.stream;
  if (const auto* s = e.get<Sequence>()) return fmt::format("s {} {}", st, s->id);
  if (const auto* d = e.get<Discard>())
    return fmt::format("d {} {} {} {} {}", st, d->event.key, d->event.t_event, to_string(d->event.action), d->stage);
  if (const auto* r = e.get<ErrorReport>()) return fmt::format("x {} {} {} {}", st, r->node, r->where, r->message);
  if (e.type() == MsgType::kEndOfStream) return fmt::format("e {}", st);
  return {};
}

void tally(Counters& c, const Envelope& e) {
  // A DAG's tally sees what each branch delivers: count each sequence, discard, error and end once.
  if (c.dedupe) {
    const std::string key = tally_key(e);
    if (!key.empty() && !c.seen.insert(key).second) return;
  }
  c.out_by_type[Counters::slot(e.type())] += sample_count(e);
  switch (e.type()) {
    case MsgType::kSequence: ++c.sequences; break;
    case MsgType::kDiscard: ++c.discarded; break;
    case MsgType::kError:
      ++c.errors;
      if (e.get<ErrorReport>()->fatal) ++c.fatal;
      break;
    case MsgType::kEndOfStream: ++c.streams_ended; break;
    default: break;
  }
}

RunStats stats_of(const Counters& c, std::int64_t recordings, double seconds) {
  RunStats s;
  s.recordings = recordings;
  s.envelopes = c.envelopes;
  for (int t : {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 100, 101}) {
    auto type = static_cast<MsgType>(t);
    std::int64_t r = c.read_by_type[Counters::slot(type)], o = c.out_by_type[Counters::slot(type)];
    if (r) s.samples[to_string(type)] = r;
    if (o) s.emitted[to_string(type)] = o;
  }
  s.errors = c.errors;
  s.fatal_errors = c.fatal;
  s.sequences = c.sequences;
  s.discarded = c.discarded;
  s.seconds = seconds;
  return s;
}

/// Periodic progress on stderr: one rewritten line on a terminal, log lines otherwise.
class Progress {
 public:
  Progress(const Counters& c, std::int64_t streams, double interval_s) : c_(c), streams_(streams) {
    if (interval_s <= 0) return;
    tty_ = ::isatty(2);
    thread_ = std::thread([this, interval_s] {
      std::unique_lock<std::mutex> lock(m_);
      auto t0 = std::chrono::steady_clock::now();
      while (!cv_.wait_for(lock, std::chrono::duration<double>(interval_s), [this] { return stop_; })) print(t0, false);
      print(t0, true);
    });
  }
  ~Progress() {
    if (!thread_.joinable()) return;
    { std::lock_guard<std::mutex> lock(m_); stop_ = true; }
    cv_.notify_all();
    thread_.join();
  }

 private:
  void print(std::chrono::steady_clock::time_point t0, bool last) {
    double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::int64_t done = c_.streams_ended, n = streams_;
    std::string bar;
    if (n > 0) {
      const int w = 24;
      const int f = static_cast<int>(std::clamp<std::int64_t>(w * done / std::max<std::int64_t>(n, 1), 0, w));
      bar = "[" + std::string(f, '#') + std::string(w - f, '.') + "] ";
    }
    std::int64_t samples = 0;
    for (const auto& v : c_.read_by_type) samples += v;
    std::string line = fmt::format("{}{}/{} recordings, {:.2f} M samples read, {} sequences, {} discarded, {} errors, {:.1f} s",
                                   bar, done, n, samples / 1e6, c_.sequences.load(), c_.discarded.load(),
                                   c_.errors.load(), s);
    if (tty_) std::fprintf(stderr, "\r%s%s", line.c_str(), last ? "\n" : "");
    else std::fprintf(stderr, "progress: %s\n", line.c_str());
    std::fflush(stderr);
  }
  const Counters& c_;
  std::int64_t streams_;
  bool tty_ = false, stop_ = false;
  std::mutex m_;
  std::condition_variable cv_;
  std::thread thread_;
};

// ------------------------------------------------------------------------------ the graph

// Debian's libtbb is not built with TSan, so TSan cannot see that TBB hands a message from the
// thread that put it to the thread whose body takes it (the scheduler's atomics are inside
// libtbb.so). Each put marks the message's heap payload as released and each body marks it as
// acquired: the happens-before TBB guarantees for that message, and no more. No-ops without TSan.
inline void handed_over(const void* payload) {
#if defined(PR_TSAN)
  if (payload) __tsan_release(const_cast<void*>(payload));
#endif
}
inline void taken_over(const void* payload) {
#if defined(PR_TSAN)
  if (payload) __tsan_acquire(const_cast<void*>(payload));
#endif
}
inline void handed_over(const Envelope& e) { handed_over(e.payload.get()); }
inline void taken_over(const Envelope& e) { taken_over(e.payload.get()); }
// Likewise, what a body did happens before the wait_for_all that finds its graph quiet.
struct BodyScope {
  const flow::graph* g;
  ~BodyScope() { handed_over(g); }
};
// And a serial body (a serial node's or an input_node's) happens before that body's next call,
// which TBB may run on another thread: a node's own state (a Node, the tally's set of seen items)
// passes from one call to the next. `state` is what the calls share.
struct SerialBody {
  const void* state;
  explicit SerialBody(const void* s) : state(s) { taken_over(state); }
  ~SerialBody() { handed_over(state); }
  SerialBody(const SerialBody&) = delete;
  SerialBody& operator=(const SerialBody&) = delete;
};
void wait_quiet(flow::graph& g) {
  g.wait_for_all();
  taken_over(&g);
}

struct SourceItem {
  std::size_t source = 0;
  bool end = false;
  Envelope env;
};

using Limiter = flow::limiter_node<SourceItem>;
using Ports = std::tuple<Envelope>;
using MFNode = flow::multifunction_node<Envelope, Ports>;
using MergeNode = flow::multifunction_node<SourceItem, Ports>;

/// Accumulated seconds of work per stage (thread-safe: parse stages run concurrently).
struct Profile {
  bool on = false;
  std::mutex m;
  std::map<std::string, double> seconds;
  void add(const std::string& stage, double s) {
    std::lock_guard<std::mutex> lock(m);
    seconds[stage] += s;
  }
};
struct Stopwatch {
  Profile* p;
  const std::string* stage;
  std::chrono::steady_clock::time_point t0;
  Stopwatch(Profile* prof, const std::string* s) : p(prof->on ? prof : nullptr), stage(s) {
    if (p) t0 = std::chrono::steady_clock::now();
  }
  ~Stopwatch() {
    if (p) p->add(*stage, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
};

/// Releases one unit of a file's limiter when the last envelope carrying it is destroyed.
template <class Item>
struct Throttle {
  flow::limiter_node<Item>* limiter = nullptr;
  std::atomic<bool> alive{true};  // false once the graph is being torn down
};
template <class Item>
struct ThrottleToken : FlowToken {
  explicit ThrottleToken(std::shared_ptr<Throttle<Item>> t) : throttle(std::move(t)) {}
  ~ThrottleToken() override {
    if (throttle->alive) throttle->limiter->decrementer().try_put(flow::continue_msg());
  }
  std::shared_ptr<Throttle<Item>> throttle;
};

/// A Node inside a TBB body: the emitter stamps sequence numbers and puts to the output port.
struct NodeRunner {
  std::unique_ptr<Node> node;
  std::string stage;
  Profile* profile = nullptr;
  MFNode::output_ports_type* ports = nullptr;
  StampingEmitter emitter{[this](Envelope e) {
    handed_over(e);
    std::get<0>(*ports).try_put(std::move(e));
  }};
};

/// Pulls one Source (a file of a recording, or a network link) from an input_node body.
struct SourceRunner {
  std::unique_ptr<Source> source;
  std::string stage;
  Profile* profile = nullptr;
  std::size_t index = 0;
  std::shared_ptr<Throttle<SourceItem>> throttle;
  bool ended = false;
  Counters* counters = nullptr;

  SourceItem next(tbb::flow_control& fc) {
    SourceItem item;
    item.source = index;
    if (ended) {
      fc.stop();
      return item;
    }
    Stopwatch w(profile, &stage);
    try {
      if (source->next(item.env)) {
        ++counters->envelopes;
        counters->read_by_type[Counters::slot(item.env.type())] += sample_count(item.env);
      } else {
        ended = true;
        item.end = true;
      }
    } catch (const std::exception& ex) {
      // A source that throws has ended; what it read so far stays, the rest of the run goes on.
      spdlog::error("{}: {}", source->name(), ex.what());
      item.env = make_envelope(0, 0, 0, ErrorReport{source->name(), source->name(), ex.what(), false});
      ended = true;
    }
    item.env.token = std::make_shared<ThrottleToken<SourceItem>>(throttle);
    handed_over(item.env);
    return item;
  }
};


/// A file whose records are parsed on any thread: chunk reader → parse (unlimited) → sequencer →
/// order (serial). Bounded by a limiter on chunks, released when a chunk's envelopes are consumed.
struct ChunkItem {
  std::size_t index = 0;
  bool last = false;
  std::shared_ptr<RawChunk> raw;
  std::shared_ptr<ParsedChunk> parsed;
  std::shared_ptr<FlowToken> token;
};
using ChunkLimiter = flow::limiter_node<ChunkItem>;

struct ParallelRunner {
  ParallelSource* source = nullptr;
  std::string read_stage, parse_stage, order_stage;
  Profile* profile = nullptr;
  std::unique_ptr<Source> owner;
  std::size_t merge_index = 0;
  std::size_t next_index = 0;
  bool ended = false;
  std::shared_ptr<Throttle<ChunkItem>> throttle;
  Counters* counters = nullptr;
  std::unique_ptr<flow::input_node<ChunkItem>> input;
  std::unique_ptr<ChunkLimiter> limiter;
  std::unique_ptr<flow::function_node<ChunkItem, ChunkItem>> parse;
  std::unique_ptr<flow::sequencer_node<ChunkItem>> sequencer;
  std::unique_ptr<flow::multifunction_node<ChunkItem, std::tuple<SourceItem>>> order;
};

struct Built {
  Profile profile;
  flow::graph g;
  std::vector<std::unique_ptr<ParallelRunner>> parallel;
  std::vector<std::unique_ptr<flow::input_node<SourceItem>>> inputs;
  std::vector<std::unique_ptr<Limiter>> limiters;
  std::vector<std::shared_ptr<Throttle<SourceItem>>> throttles;
  std::vector<std::unique_ptr<SourceRunner>> source_runners;
  std::vector<std::unique_ptr<MergeNode>> merges;
  std::vector<std::unique_ptr<StreamMerger>> mergers;
  std::vector<std::vector<std::unique_ptr<NodeRunner>>> chains;  // per recording
  std::vector<std::vector<std::unique_ptr<MFNode>>> chain_nodes;
  std::vector<std::unique_ptr<NodeRunner>> shared;
  std::vector<std::unique_ptr<MFNode>> shared_nodes;
  std::unique_ptr<flow::function_node<Envelope>> sink;
  Counters counters;
  std::int64_t streams = 0;

  ~Built() {
    // Tokens must not touch limiters once the graph is gone.
    for (auto& t : throttles) t->alive = false;
    for (auto& p : parallel) p->throttle->alive = false;
  }
};

std::unique_ptr<MFNode> wrap(flow::graph& g, NodeRunner* r) {
  r->stage = "node " + r->node->type();
  return std::make_unique<MFNode>(g, flow::serial, [r, gp = &g](const Envelope& e, MFNode::output_ports_type& ports) {
    BodyScope body{gp};
    SerialBody serial{r};
    taken_over(e);
    r->ports = &ports;
    Stopwatch w(r->profile, &r->stage);
    process_safely(*r->node, e, r->emitter);
  });
}

SourceRunner* add_source(Built& b, std::unique_ptr<Source> src, std::size_t index, std::size_t in_flight) {
  auto runner = std::make_unique<SourceRunner>();
  runner->source = std::move(src);
  runner->index = index;
  runner->counters = &b.counters;
  runner->profile = &b.profile;
  runner->stage = "read " + runner->source->name();
  runner->throttle = std::make_shared<Throttle<SourceItem>>();
  b.limiters.push_back(std::make_unique<Limiter>(b.g, in_flight));
  runner->throttle->limiter = b.limiters.back().get();
  b.throttles.push_back(runner->throttle);
  SourceRunner* raw = runner.get();
  b.inputs.push_back(std::make_unique<flow::input_node<SourceItem>>(b.g, [raw, gp = &b.g](tbb::flow_control& fc) {
    BodyScope body{gp};
    SerialBody serial{raw};
    return raw->next(fc);
  }));
  flow::make_edge(*b.inputs.back(), *b.limiters.back());
  b.source_runners.push_back(std::move(runner));
  return raw;
}

/// Wires a ParallelSource; its ordered envelopes reach `merge` as source `index`.
void add_parallel_source(Built& b, std::unique_ptr<Source> src, std::size_t index, std::size_t in_flight,
                         flow::receiver<SourceItem>& merge) {
  auto r = std::make_unique<ParallelRunner>();
  r->source = static_cast<ParallelSource*>(src.get());
  r->owner = std::move(src);
  r->merge_index = index;
  r->counters = &b.counters;
  r->profile = &b.profile;
  r->read_stage = "read " + r->source->name();
  r->parse_stage = "parse " + r->source->name() + " (parallel)";
  r->order_stage = "order " + r->source->name();
  r->throttle = std::make_shared<Throttle<ChunkItem>>();
  ParallelRunner* p = r.get();
  const flow::graph* gp = &b.g;
  r->input = std::make_unique<flow::input_node<ChunkItem>>(b.g, [p, gp](tbb::flow_control& fc) {
    BodyScope body{gp};
    SerialBody serial{&p->next_index};  // not p: the ordering body below keys on p and runs beside this one
    ChunkItem item;
    if (p->ended) {
      fc.stop();
      return item;
    }
    item.index = p->next_index++;
    item.raw = std::make_shared<RawChunk>();
    item.raw->index = item.index;
    bool more = false;
    Stopwatch w(p->profile, &p->read_stage);
    try {
      more = p->source->read_chunk(*item.raw);
    } catch (const std::exception& ex) {
      spdlog::error("{}: {}", p->source->name(), ex.what());
      item.raw->read_error = ex.what();
      item.raw->read_error_where = p->source->name();
    }
    item.last = !more || item.raw->last || !item.raw->read_error.empty();
    if (!more && item.raw->read_error.empty()) item.raw.reset();  // an empty end marker
    p->ended = item.last;
    item.token = std::make_shared<ThrottleToken<ChunkItem>>(p->throttle);
    handed_over(item.raw.get());
    return item;
  });
  r->limiter = std::make_unique<ChunkLimiter>(b.g, in_flight);
  r->throttle->limiter = r->limiter.get();
  r->parse = std::make_unique<flow::function_node<ChunkItem, ChunkItem>>(b.g, flow::unlimited, [p, gp](ChunkItem item) {
    BodyScope body{gp};
    taken_over(item.raw.get());
    if (item.raw) {
      Stopwatch w(p->profile, &p->parse_stage);
      try {
        item.parsed = p->source->parse_chunk(*item.raw);
      } catch (const std::exception& ex) {
        spdlog::error("{}: {}", p->source->name(), ex.what());
      }
      item.raw.reset();
    }
    handed_over(item.parsed.get());
    return item;
  });
  r->sequencer = std::make_unique<flow::sequencer_node<ChunkItem>>(b.g, [](const ChunkItem& c) { return c.index; });
  r->order = std::make_unique<flow::multifunction_node<ChunkItem, std::tuple<SourceItem>>>(
      b.g, flow::serial, [p, gp](const ChunkItem& item, auto& ports) {
        BodyScope body{gp};
        SerialBody serial{p};
        taken_over(item.parsed.get());
        std::vector<Envelope> out;
        {
          Stopwatch w(p->profile, &p->order_stage);
          p->source->order_chunk(item.parsed.get(), item.last, out);
        }
        for (auto& e : out) {
          ++p->counters->envelopes;
          p->counters->read_by_type[Counters::slot(e.type())] += sample_count(e);
          e.token = item.token;
          handed_over(e);
          std::get<0>(ports).try_put(SourceItem{p->merge_index, false, std::move(e)});
        }
        if (item.last) std::get<0>(ports).try_put(SourceItem{p->merge_index, true, Envelope{}});
      });
  flow::make_edge(*r->input, *r->limiter);
  flow::make_edge(*r->limiter, *r->parse);
  flow::make_edge(*r->parse, *r->sequencer);
  flow::make_edge(*r->sequencer, *r->order);
  flow::make_edge(std::get<0>(r->order->output_ports()), merge);
  b.parallel.push_back(std::move(r));
}

/// The recordings named in `only` (all when it is empty), in their order.
std::vector<Recording> keep_only(std::vector<Recording> recs, const std::set<std::string>& only) {
  if (only.empty()) return recs;
  std::vector<Recording> kept;
  for (auto& r : recs)
    if (only.count(r.info.recording)) kept.push_back(std::move(r));
  return kept;
}

RunStats run_sequential(const GraphSpec& spec, const RunOptions& opt) {
  const auto& reg = Registry::instance();
  const NodeSpec& head = spec.nodes.front();
  std::vector<std::unique_ptr<Node>> per_stream, shared;
  for (std::size_t i = 1; i < spec.nodes.size(); ++i) {
    auto n = reg.make(spec.nodes[i].type, spec.nodes[i].params);
    (shared.empty() && n->placement() == Placement::kPerStream ? per_stream : shared).push_back(std::move(n));
  }
  Counters c;
  auto t0 = std::chrono::steady_clock::now();
  // As in the graph: the tally sees what the per-stream part delivers to the shared part.
  const bool has_tail = !shared.empty();
  SequentialPipeline tail(std::move(shared), [&](const Envelope& e) { tally(c, e); });
  SequentialPipeline pipe(std::move(per_stream), [&](const Envelope& e) {
    tally(c, e);
    if (has_tail) tail.push(e);
  });
  auto count = [&](const Envelope& e) {
    ++c.envelopes;
    c.read_by_type[Counters::slot(e.type())] += sample_count(e);
  };
  // Counts what each source reads, as the graph runner does (not the stream's header and end).
  struct Counting : Source {
    std::unique_ptr<Source> inner;
    std::function<void(const Envelope&)> count;
    std::string name() const override { return inner->name(); }
    bool next(Envelope& out) override {
      if (!inner->next(out)) return false;
      count(out);
      return true;
    }
  };
  auto count_in = [&](const Envelope& e) { pipe.push(e); };
  std::int64_t n = 0;
  if (reg.is_link(head.type)) {
    auto link = reg.open_link(head.type, head.params);
    Envelope e;
    for (;;) {
      try {
        if (!link->next(e)) break;
      } catch (const std::exception& ex) {
        count_in(make_envelope(0, 0, 0, ErrorReport{link->name(), link->name(), ex.what(), false}));
        break;
      }
      count(e);
      count_in(e);
    }
  } else {
    auto recs = keep_only(reg.open(head.type, head.params), opt.only_recordings);
    n = static_cast<std::int64_t>(recs.size());
    Progress progress(c, n, opt.progress_interval_s);
    for (std::size_t r = 0; r < recs.size(); ++r) {
      for (auto& src : recs[r].sources) {
        auto wrapped = std::make_unique<Counting>();
        wrapped->inner = std::move(src);
        wrapped->count = count;
        src = std::move(wrapped);
      }
      read_recording_sequentially(r + 1, recs[r], count_in);
    }
  }
  pipe.finish();
  tail.finish();
  return stats_of(c, n, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
}

}  // namespace

RunStats run_graph(const GraphSpec& spec, const RunOptions& opt) {
  const auto& reg = Registry::instance();
  const std::size_t n = spec.nodes.size();
  const auto edges = spec.all_edges();
  const bool chain = spec.is_chain();
  auto label = [&](std::size_t i) {
    const NodeSpec& ns = spec.nodes[i];
    const std::string pos = ns.pos.str();
    return fmt::format("element {} ({}{})", i + 1, element_label(ns), pos.empty() ? "" : " at " + pos);
  };
  // Structure (names, cycles, dangling branches, sources) and port types, with positions.
  check_graph(spec);
  std::vector<std::vector<std::size_t>> succ(n), pred(n);
  for (const auto& e : edges) {
    succ[e.from].push_back(e.to);
    pred[e.to].push_back(e.from);
  }
  auto is_source = [&](std::size_t i) { return reg.is_reader(spec.nodes[i].type) || reg.is_link(spec.nodes[i].type); };
  std::vector<std::size_t> sources;
  for (std::size_t i = 0; i < n; ++i)
    if (is_source(i)) sources.push_back(i);
  // Topological order (Kahn; ties by index, so a chain runs in its written order).
  std::vector<std::size_t> order, indegree(n);
  for (std::size_t i = 0; i < n; ++i) indegree[i] = pred[i].size();
  for (std::size_t i = 0; i < n; ++i)
    if (indegree[i] == 0) order.push_back(i);
  for (std::size_t k = 0; k < order.size(); ++k)
    for (std::size_t v : succ[order[k]])
      if (--indegree[v] == 0) order.push_back(v);
  // Build every node once up front so parameter errors surface before anything runs.
  std::vector<std::unique_ptr<Node>> probe(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (is_source(i)) continue;
    try {
      probe[i] = reg.make(spec.nodes[i].type, spec.nodes[i].params);
    } catch (const ConfigError& e) {
      throw ConfigError(fmt::format("{}: {}", label(i), e.what()));
    }
  }
  if (opt.sequential) {
    if (!chain) throw ConfigError("--sequential runs one chain; this graph has branches or joins (run it on 1 thread)");
    probe.clear();
    return run_sequential(spec, opt);
  }
  // Shared: a shared node and everything downstream of one (one instance for all streams).
  std::vector<bool> shared(n, false);
  for (std::size_t i : order) {
    if (is_source(i)) continue;
    shared[i] = probe[i]->placement() == Placement::kShared;
    for (std::size_t p : pred[i]) shared[i] = shared[i] || shared[p];
  }

  std::optional<tbb::global_control> gc;
  if (opt.threads > 0) gc.emplace(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(opt.threads));

  auto b = std::make_unique<Built>();
  b->profile.on = opt.profile;
  b->counters.dedupe = !chain;
  auto t0 = std::chrono::steady_clock::now();
  Counters* counters = &b->counters;
  b->sink = std::make_unique<flow::function_node<Envelope>>(b->g, flow::serial, [counters, gp = &b->g](const Envelope& e) {
    BodyScope body{gp};
    SerialBody serial{counters};
    taken_over(e);
    tally(*counters, e);
  });

  // Shared nodes, in topological order; a shared leaf's output is tallied.
  std::vector<MFNode*> shared_of(n, nullptr);
  for (std::size_t i : order) {
    if (!shared[i]) continue;
    auto r = std::make_unique<NodeRunner>();
    r->node = std::move(probe[i]);
    r->profile = &b->profile;
    b->shared_nodes.push_back(wrap(b->g, r.get()));
    b->shared.push_back(std::move(r));
    shared_of[i] = b->shared_nodes.back().get();
  }
  for (std::size_t i : order) {
    if (!shared[i]) continue;
    for (std::size_t v : succ[i]) flow::make_edge(std::get<0>(shared_of[i]->output_ports()), *shared_of[v]);
    if (succ[i].empty()) flow::make_edge(std::get<0>(shared_of[i]->output_ports()), *b->sink);
  }

  // One stream's per-stream nodes: those reachable from `src` through per-stream nodes, each
  // instantiated for this stream (the first instance is the probe). Returns what the source's
  // output feeds. What leaves the per-stream part (a node with no per-stream successor) is tallied.
  auto build_stream = [&](std::size_t src) {
    std::vector<bool> mine(n, false);
    std::vector<std::size_t> stack(succ[src].begin(), succ[src].end());
    while (!stack.empty()) {
      const std::size_t i = stack.back();
      stack.pop_back();
      if (shared[i] || mine[i]) continue;
      mine[i] = true;
      stack.insert(stack.end(), succ[i].begin(), succ[i].end());
    }
    std::vector<MFNode*> inst(n, nullptr);
    std::vector<std::unique_ptr<NodeRunner>> runners;
    std::vector<std::unique_ptr<MFNode>> nodes;
    for (std::size_t i : order) {
      if (!mine[i]) continue;
      int inputs = 0;
      for (std::size_t p : pred[i]) inputs += (p == src || mine[p]);
      if (inputs > 1)
        throw ConfigError(fmt::format("{} joins two branches of one stream, whose messages would interleave in no "
                                      "fixed order; join streams of different sources, or join into a shared element",
                                      label(i)));
      auto r = std::make_unique<NodeRunner>();
      r->node = probe[i] ? std::move(probe[i]) : reg.make(spec.nodes[i].type, spec.nodes[i].params);
      r->profile = &b->profile;
      nodes.push_back(wrap(b->g, r.get()));
      runners.push_back(std::move(r));
      inst[i] = nodes.back().get();
    }
    for (std::size_t i : order) {
      if (!mine[i]) continue;
      bool exit = true;
      for (std::size_t v : succ[i]) {
        flow::make_edge(std::get<0>(inst[i]->output_ports()), mine[v] ? *inst[v] : *shared_of[v]);
        exit = exit && !mine[v];
      }
      if (exit) flow::make_edge(std::get<0>(inst[i]->output_ports()), *b->sink);
    }
    std::vector<flow::receiver<Envelope>*> targets;
    bool to_sink = true;
    for (std::size_t v : succ[src]) {
      targets.push_back(mine[v] ? static_cast<flow::receiver<Envelope>*>(inst[v]) : shared_of[v]);
      to_sink = to_sink && !mine[v];
    }
    if (to_sink) targets.push_back(b->sink.get());
    b->chains.push_back(std::move(runners));
    b->chain_nodes.push_back(std::move(nodes));
    return targets;
  };

  // Streams are numbered 1, 2, ... over every reader's recordings in source order. With several
  // sources, a link's streams are moved to their own range so that no two streams share an id.
  StreamId next_stream = 1;
  for (std::size_t li = 0; li < sources.size(); ++li) {
    const std::size_t src = sources[li];
    const NodeSpec& head = spec.nodes[src];
    // A source's parameter errors name the element and where it was written.
    auto opened = [&](auto&& open) {
      try {
        return open();
      } catch (const ConfigError& e) {
        throw ConfigError(fmt::format("{}: {}", label(src), e.what()));
      }
    };
    if (reg.is_link(head.type)) {
      auto targets = build_stream(src);
      auto link = opened([&] { return reg.open_link(head.type, head.params); });
      add_source(*b, std::move(link), 0, opt.in_flight_per_file);
      const StreamId offset = sources.size() > 1 ? (static_cast<StreamId>(li) + 1) << 48 : 0;
      // The link's envelopes are already merged streams: unwrap and pass on.
      auto unwrap = std::make_unique<MergeNode>(b->g, flow::serial, [offset, gp = &b->g](const SourceItem& it, MergeNode::output_ports_type& p) {
        BodyScope body{gp};
        if (it.end) return;
        taken_over(it.env);
        Envelope e = it.env;
        if (offset && e.header.stream != 0) e.header.stream = offset | (e.header.stream & ((StreamId{1} << 48) - 1));
        handed_over(e);
        std::get<0>(p).try_put(std::move(e));
      });
      flow::make_edge(*b->limiters.back(), *unwrap);
      for (auto* t : targets) flow::make_edge(std::get<0>(unwrap->output_ports()), *t);
      b->merges.push_back(std::move(unwrap));
      continue;
    }
    auto recs = keep_only(opened([&] { return reg.open(head.type, head.params); }), opt.only_recordings);
    b->streams += static_cast<std::int64_t>(recs.size());
    for (std::size_t r = 0; r < recs.size(); ++r) {
      auto targets = build_stream(src);
      const std::size_t n_src = recs[r].sources.size();
      b->mergers.push_back(std::make_unique<StreamMerger>(next_stream++, recs[r], n_src));
      StreamMerger* merger = b->mergers.back().get();
      auto merge = std::make_unique<MergeNode>(b->g, flow::serial, [merger, gp = &b->g](const SourceItem& it, MergeNode::output_ports_type& p) {
        BodyScope body{gp};
        SerialBody serial{merger};
        taken_over(it.env);
        if (it.end) merger->end(it.source);
        else merger->push(it.source, it.env);
        Envelope e;
        while (merger->pop(e)) {
          handed_over(e);
          std::get<0>(p).try_put(std::move(e));
        }
      });
      for (std::size_t i = 0; i < n_src; ++i) {
        if (dynamic_cast<ParallelSource*>(recs[r].sources[i].get())) {
          add_parallel_source(*b, std::move(recs[r].sources[i]), i, opt.in_flight_per_file, *merge);
        } else {
          add_source(*b, std::move(recs[r].sources[i]), i, opt.in_flight_per_file);
          flow::make_edge(*b->limiters.back(), *merge);
        }
      }
      for (auto* t : targets) flow::make_edge(std::get<0>(merge->output_ports()), *t);
      if (n_src == 0) {
        // Nothing to read: the stream is just its header and end.
        Envelope e;
        while (merger->pop(e)) {
          handed_over(e);
          std::get<0>(merge->output_ports()).try_put(e);
        }
      }
      b->merges.push_back(std::move(merge));
    }
  }
  {
    Progress progress(b->counters, b->streams, opt.progress_interval_s);
    for (auto& in : b->inputs) in->activate();
    for (auto& p : b->parallel) p->input->activate();
    wait_quiet(b->g);
    // End of the run: finish nodes upstream first (each stream's in topological order, then the
    // shared ones), letting each one's output drain.
    for (std::size_t c = 0; c < b->chains.size(); ++c)
      for (std::size_t i = 0; i < b->chains[c].size(); ++i) {
        NodeRunner& r = *b->chains[c][i];
        MFNode& node = *b->chain_nodes[c][i];
        r.ports = &node.output_ports();
        finish_safely(*r.node, r.emitter);
        wait_quiet(b->g);
      }
    for (std::size_t i = 0; i < b->shared.size(); ++i) {
      NodeRunner& r = *b->shared[i];
      r.ports = &b->shared_nodes[i]->output_ports();
      finish_safely(*r.node, r.emitter);
      wait_quiet(b->g);
    }
  }
  double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  RunStats stats = stats_of(b->counters, b->streams, secs);
  stats.profile = b->profile.seconds;
  return stats;
}

}  // namespace pr
