// primereach bench live — latency and capacity of the live graph (`primereach live`), in one
// process: the receiver graph, a subscriber on its PUB socket, and the clients (one thread and
// one PUSH socket per stream) all share the machine's cores, so the figures are pessimistic for a
// receiver that has the machine to itself. The synthetic headsets tick out of phase (headset i of
// n starts i/n of a 100-ms batch period late), as independent devices do; in phase, every event of
// all streams arrives in one burst and the last waits for the others (p99 ~25 ms at 64 streams).
//   (a) an external `event` message received → its prime published, N synthetic Aria Gen 2-rate
//       streams at 1× (pose 10 Hz, gaze 30 Hz, hands 10 Hz, batches every 100 ms, one event per
//       stream per second);
//   (b) the decisive sample received → event and answer (prime or discard) published, for the in-hand path (a
//       generated ADT recording with objects, replayed as recorded) and the reach path (the same
//       recording with --profile gen2: device-frame hands, no objects), with the detector's
//       look-ahead in device time (decisive sample's time − t_e);
//   (c) the most concurrent Gen 2-rate streams kept up with at 1×: no overflow, every event
//       answered, p99 event → prime below 100 ms.
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <thread>
#include <unistd.h>
#include <zmq.hpp>

#include "app/cli.hpp"
#include "app/live_cmd.hpp"
#include "graphs/registry.hpp"
#include "graphs/runner.hpp"
#include "nodes/live/replay.hpp"
#include "nodes/live/wall_clock.hpp"
#include "nodes/live_source.hpp"
#include "nodes/sim/scenario.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr::cli {

namespace {


struct Stats {
  std::size_t n = 0;
  double p50 = 0, p99 = 0, max = 0;
};
Stats stats_of(std::vector<double> v) {
  Stats s;
  s.n = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  auto at = [&](double q) { return v[std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1) + 0.5))]; };
  s.p50 = at(0.5);
  s.p99 = at(0.99);
  s.max = v.back();
  return s;
}
std::string row(const std::string& name, const Stats& s, const std::string& unit = "ms") {
  return fmt::format("| {:<58} | {:>6} | {:>8.2f} | {:>8.2f} | {:>8.2f} | {} |\n", name, s.n, s.p50, s.p99, s.max, unit);
}
json to_json(const Stats& s) { return {{"n", s.n}, {"p50", s.p50}, {"p99", s.p99}, {"max", s.max}}; }

/// The live graph in a thread of this process, publishing on `publish`.
class Receiver {
 public:
  Receiver(const std::string& listen, const std::string& publish, const std::string& out, bool profile) {
    LiveArgs a;
    a.listen = listen;
    a.publish = publish;
    a.out = out;
    a.progress_s = 0;
    a.idle_s = 5;
    fs::remove_all(out);
    fs::create_directories(out);
    LiveSource::reset_stop();
    spec_ = live_graph(a);
    thread_ = std::thread([this, profile] {
      RunOptions opt;
      opt.in_flight_per_file = 64;
      opt.threads = live_threads(0);
      opt.profile = profile;
      stats_ = run_graph(spec_, opt);
      for (const auto& [stage, sec] : stats_.profile) spdlog::info("bench live: {:>8.3f} s  {}", sec, stage);
    });
  }
  /// Ends the session (as SIGINT would) and returns the per-stream counters.
  json stop(const std::string& out) {
    LiveSource::request_stop();
    thread_.join();
    LiveSource::reset_stop();
    std::ifstream in(out + "/live_counters.json");
    return in.good() ? json::parse(in) : json::object();
  }

 private:
  GraphSpec spec_;
  RunStats stats_;
  std::thread thread_;
};

/// Collects every published item with the wall time it reached the subscriber.
class Subscriber {
 public:
  explicit Subscriber(const std::string& endpoint) {
    sock_.set(zmq::sockopt::subscribe, "");
    sock_.set(zmq::sockopt::rcvtimeo, 50);
    sock_.set(zmq::sockopt::rcvhwm, 1000000);
    sock_.connect(endpoint);
    thread_ = std::thread([this] {
      while (!stop_) {
        zmq::message_t topic, body;
        if (!sock_.recv(topic, zmq::recv_flags::none)) continue;
        if (!topic.more() || !sock_.recv(body, zmq::recv_flags::none)) continue;
        const TimeNs now = live::wall_clock_ns();
        json j = json::from_msgpack(static_cast<const std::uint8_t*>(body.data()),
                                    static_cast<const std::uint8_t*>(body.data()) + body.size());
        j["recv_ns"] = now;
        std::lock_guard<std::mutex> lock(m_);
        items_.push_back(std::move(j));
      }
    });
  }
  std::vector<json> stop() {
    stop_ = true;
    thread_.join();
    return items_;
  }

 private:
  zmq::context_t ctx_{1};
  zmq::socket_t sock_{ctx_, zmq::socket_type::sub};
  std::atomic<bool> stop_{false};
  std::mutex m_;
  std::vector<json> items_;
  std::thread thread_;
};

/// One synthetic Gen 2 headset: paced at 1× on the wall clock, looking at a box 2 m ahead, one
/// `event` per second about it. Records when each event was sent.
void gen2_headset(zmq::context_t& ctx, const std::string& endpoint, const std::string& stream, double seconds,
                  double phase_s, std::map<std::string, TimeNs>& sent, std::mutex& sent_m,
                  std::int64_t& could_not_send) {
  zmq::socket_t sock(ctx, zmq::socket_type::push);
  sock.set(zmq::sockopt::sndhwm, 10000);
  sock.set(zmq::sockopt::linger, 2000);
  sock.connect(endpoint);
  std::uint64_t seq = 0;
  auto send = [&](live::Body b) {
    const std::string bytes = live::encode({stream, seq++, std::move(b)});
    if (!sock.send(zmq::buffer(bytes), zmq::send_flags::dontwait)) ++could_not_send;
  };
  live::Hello h;
  h.dataset = "bench";
  h.device = "synthetic-gen2";
  h.world_up = 'z';
  h.has_device_T_cpf = true;  // identity: the gaze ray starts at the device
  h.has_list = true;
  h.has = {"pose", "gaze", "hands", "event"};
  send(h);
  // Independent headsets tick out of phase with each other.
  const auto t0 = std::chrono::steady_clock::now() +
                  std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(phase_s));
  const TimeNs dev0 = 1'000'000'000;
  const int ticks = static_cast<int>(seconds * 10);
  for (int k = 1; k <= ticks; ++k) {
    std::this_thread::sleep_until(t0 + std::chrono::milliseconds(100 * k));
    const TimeNs T = dev0 + k * 100'000'000LL;
    send(PoseBatch{{{T, Pose{}}}});
    GazeSampleBatch g;
    for (int i = 2; i >= 0; --i) g.samples.push_back({T - i * 33'333'333LL, Vec3::UnitZ(), 2.0});
    send(g);
    HandSample hs;
    hs.t = T;
    hs.left_valid = hs.right_valid = true;
    hs.left_wrist = hs.left_palm = {-0.2, -0.3, 0.4};
    hs.right_wrist = hs.right_palm = {0.2, -0.3, 0.4};
    send(HandBatch{{hs}});
    if (k % 10 == 0) {
      Event e;
      e.t_event = T;
      e.action = Action::kPick;
      e.object = "box";
      e.key = fmt::format("e{}", k);
      e.target = Target::box({-0.1, -0.1, 1.9}, {0.1, 0.1, 2.1});
      const TimeNs now = live::wall_clock_ns();
      send(e);
      std::lock_guard<std::mutex> lock(sent_m);
      sent[stream + "/" + e.key] = now;
    }
  }
  send(live::Bye{});
}

struct Gen2Result {
  int streams = 0;
  Stats internal, end_to_end;
  std::size_t events_sent = 0, primes = 0;
  std::int64_t overflows = 0, could_not_send = 0;
  bool kept_up = false;
};

Gen2Result run_gen2(int n, double seconds, const std::string& work, bool profile) {
  const std::string listen = fmt::format("ipc://{}/in", work), publish = fmt::format("ipc://{}/out", work);
  Receiver receiver(listen, publish, work + "/dataset", profile);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  Subscriber sub(publish);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the PUB/SUB join
  std::map<std::string, TimeNs> sent;
  std::mutex sent_m;
  std::vector<std::int64_t> unsent(static_cast<std::size_t>(n), 0);
  // The headsets share one ZeroMQ context (one I/O thread): real ones run elsewhere, and 64
  // contexts would put 64 I/O threads on the receiver's cores.
  zmq::context_t clients_ctx(1);
  std::vector<std::thread> clients;
  for (int i = 0; i < n; ++i)
    clients.emplace_back([&, i] {
      gen2_headset(clients_ctx, listen, fmt::format("gen2-{:03d}", i), seconds, 0.1 * i / n, sent, sent_m,
                   unsent[static_cast<std::size_t>(i)]);
    });
  for (auto& t : clients) t.join();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  json counters = receiver.stop(work + "/dataset");
  auto items = sub.stop();
  Gen2Result r;
  r.streams = n;
  r.events_sent = sent.size();
  std::vector<double> internal, e2e;
  for (const auto& j : items) {
    if (j["type"] != "prime") continue;
    ++r.primes;
    internal.push_back((j["wall_out_ns"].get<TimeNs>() - j["wall_in_ns"].get<TimeNs>()) * 1e-6);
    auto it = sent.find(j["stream"].get<std::string>() + "/" + j["key"].get<std::string>());
    if (it != sent.end()) e2e.push_back((j["recv_ns"].get<TimeNs>() - it->second) * 1e-6);
  }
  r.internal = stats_of(internal);
  r.end_to_end = stats_of(e2e);
  const json streams = counters.value("streams", json::object());  // kept: items() of a temporary dangles
  for (const auto& [id, c] : streams.items()) r.overflows += c.value("overflows", 0);
  for (auto u : unsent) r.could_not_send += u;
  r.kept_up = r.overflows == 0 && r.could_not_send == 0 && r.primes == r.events_sent && r.end_to_end.p99 < 100;
  return r;
}

/// (b): a recording replayed on our own paced sender, logging (device time, wall send time).
struct SendLog {
  std::vector<std::pair<TimeNs, TimeNs>> sent;  // t_last, wall
};
void replay_logged(live::RecordingOpener open, const std::string& stream, const std::string& endpoint,
                   const live::ReplayOptions& o, SendLog& log) {
  live::ReplayPlan plan(std::move(open), stream, o);
  zmq::context_t ctx(1);
  zmq::socket_t sock(ctx, zmq::socket_type::push);
  sock.set(zmq::sockopt::sndhwm, 100000);
  sock.set(zmq::sockopt::linger, 5000);
  sock.connect(endpoint);
  const auto t0 = std::chrono::steady_clock::now();
  live::PlannedMessage m;
  while (plan.next(m)) {
    std::this_thread::sleep_until(t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                           std::chrono::duration<double>(m.pace_s / o.speed)));
    const std::string bytes = live::encode(m.msg);
    sock.send(zmq::buffer(bytes), zmq::send_flags::dontwait);
    if (m.t_last != kNoTime) log.sent.push_back({m.t_last, live::wall_clock_ns()});
  }
}

}  // namespace

void add_bench_live(CLI::App& bench, int& rc) {
  auto* cmd = bench.add_subcommand("live", "latency and capacity of the live graph (primereach live)");
  struct Opts {
    std::vector<int> streams = {1, 8, 64};
    std::vector<int> capacity = {64, 128, 192, 256};
    double seconds = 20, capacity_seconds = 10, recording_s = 60;
    std::string work = "runs/bench-live", json_out;
    bool profile = false;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--streams", o->streams, "(a): concurrent Gen 2-rate streams")->delimiter(',')->capture_default_str();
  cmd->add_option("--seconds", o->seconds, "(a): session length")->capture_default_str();
  cmd->add_option("--capacity", o->capacity, "(c): stream counts to try, ascending (stops at the first miss)")->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--capacity-seconds", o->capacity_seconds, "(c): session length per try")->capture_default_str();
  cmd->add_option("--recording-s", o->recording_s, "(b): length of the generated recording (0: skip)")
      ->capture_default_str();
  cmd->add_option("--work", o->work, "scratch folder")->capture_default_str();
  cmd->add_option("--json", o->json_out, "also write the figures as JSON");
  cmd->add_flag("--profile", o->profile, "log the receiver's seconds of work per node after each session");
  cmd->callback([o, &rc] {
    try {
      fs::create_directories(o->work);
      const std::string work = fs::absolute(o->work).string();
      json out;
      std::string table = fmt::format("| {:<58} | {:>6} | {:>8} | {:>8} | {:>8} | unit |\n", "measure", "n", "p50",
                                      "p99", "max");
      table += "|------------------------------------------------------------|--------|----------|----------|----------|------|\n";
      // (a)
      for (int n : o->streams) {
        spdlog::info("bench live (a): {} Gen 2-rate streams for {} s", n, o->seconds);
        Gen2Result r = run_gen2(n, o->seconds, work, o->profile);
        table += row(fmt::format("(a) {} streams: event received → prime published", n), r.internal);
        table += row(fmt::format("(a) {} streams: event sent → prime at a subscriber", n), r.end_to_end);
        out["a"].push_back({{"streams", n}, {"received_to_published_ms", to_json(r.internal)},
                            {"sent_to_subscriber_ms", to_json(r.end_to_end)}, {"events", r.events_sent},
                            {"primes", r.primes}, {"overflows", r.overflows}, {"could_not_send", r.could_not_send}});
        if (r.primes != r.events_sent)
          spdlog::warn("bench live (a): {} of {} events answered", r.primes, r.events_sent);
      }
      // (b)
      if (o->recording_s > 0) {
        sim::ScenarioOptions so;
        so.duration_s = o->recording_s;
        so.objects = 6;
        so.seed = 7;
        so.out_dir = work + "/recording";
        sim::write_scenario(so);
        const std::string listen = fmt::format("ipc://{}/in", work), publish = fmt::format("ipc://{}/out", work);
        Receiver receiver(listen, publish, work + "/dataset-b", o->profile);
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
        Subscriber sub(publish);
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
        auto open = [&] {
          Params p;
          p.set("path", so.out_dir);
          return std::move(Registry::instance().open("adt_reader", p).front());
        };
        live::ReplayOptions as_recorded, gen2;
        gen2.profile = "gen2";
        SendLog in_hand_log, reach_log;
        spdlog::info("bench live (b): a {:.0f}-s recording at 1x, as recorded and as Gen 2", o->recording_s);
        std::thread a([&] { replay_logged(open, "in_hand", listen, as_recorded, in_hand_log); });
        std::thread b([&] { replay_logged(open, "reach", listen, gen2, reach_log); });
        a.join();
        b.join();
        std::this_thread::sleep_for(std::chrono::milliseconds(500));
        receiver.stop(work + "/dataset-b");
        auto items = sub.stop();
        for (const char* path : {"in_hand", "reach"}) {
          const SendLog& log = std::string(path) == "in_hand" ? in_hand_log : reach_log;
          std::map<std::string, std::vector<double>> processing, lookahead;
          for (const auto& j : items) {
            if (j["stream"] != path || j["type"] == "sequence") continue;
            // A discard answers an event as a prime does (reach targets are often not looked at).
            const std::string kind = j["type"] == "event" ? "event" : "answer";
            const TimeNs in = j["wall_in_ns"], outt = j["wall_out_ns"], te = j["t_event_ns"];
            processing[kind].push_back((outt - in) * 1e-6);
            // The decisive sample: the last one sent before the decisive input arrived.
            TimeNs t_decisive = kNoTime;
            for (const auto& [t, w] : log.sent)
              if (w <= in) t_decisive = std::max(t_decisive, t);
            if (t_decisive != kNoTime) lookahead[kind].push_back((t_decisive - te) * 1e-9);
          }
          for (const char* type : {"event", "answer"}) {
            Stats p = stats_of(processing[type]), l = stats_of(lookahead[type]);
            table += row(fmt::format("(b) {}: decisive sample received → {} published", path, type), p);
            table += row(fmt::format("(b) {}: {} look-ahead (decisive sample − t_e)", path, type), l, "s device");
            out["b"][path][type] = {{"received_to_published_ms", to_json(p)}, {"lookahead_s", to_json(l)}};
          }
        }
      }
      // (c)
      int kept = 0;
      for (int n : o->capacity) {
        spdlog::info("bench live (c): {} Gen 2-rate streams for {} s", n, o->capacity_seconds);
        Gen2Result r = run_gen2(n, o->capacity_seconds, work, o->profile);
        out["c"].push_back({{"streams", n}, {"kept_up", r.kept_up}, {"sent_to_subscriber_ms", to_json(r.end_to_end)},
                            {"overflows", r.overflows}, {"could_not_send", r.could_not_send},
                            {"answered", r.primes}, {"events", r.events_sent}});
        table += row(fmt::format("(c) {} streams: event sent → prime at a subscriber{}", n, r.kept_up ? "" : " (MISSED)"),
                     r.end_to_end);
        if (!r.kept_up) break;
        kept = n;
      }
      out["c_max_streams"] = kept;
      std::cout << fmt::format("bench live ({} cores; receiver, subscriber and clients share them):\n\n", std::thread::hardware_concurrency())
                << table
                << fmt::format("\n(c) most concurrent Gen 2-rate streams kept up with at 1x: {} (of those tried: no "
                               "overflow, every event answered, p99 < 100 ms)\n",
                               kept);
      if (!o->json_out.empty()) std::ofstream(o->json_out) << out.dump(2) << "\n";
      rc = kOk;
    } catch (const std::exception& e) {
      spdlog::error("bench live: {}", e.what());
      rc = kSoftware;
    }
  });
}

}  // namespace pr::cli
