#include "nodes/live_source.hpp"

#include <cstdio>
#include <future>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <unistd.h>
#include <zmq.hpp>

#include "nodes/algo/aria.hpp"
#include "nodes/io/atomic_file.hpp"
#include "nodes/live/wall_clock.hpp"

namespace pr {

namespace {

std::atomic<bool> g_stop_requested{false};  // lock-free, so a signal handler may set it
static_assert(std::atomic<bool>::is_always_lock_free);

const char* kUnidentified = "(unidentified)";


/// The stream id and seq of a message that failed later checks, if its map has them.
std::pair<std::string, long long> identify(std::string_view bytes) {
  try {
    live::Message m = live::decode(bytes);
    return {m.stream, static_cast<long long>(m.seq)};
  } catch (const live::Malformed& e) {
    return {e.stream, e.seq};
  }
}

template <class Sample>
std::size_t drop_late(std::vector<Sample>& samples, TimeNs& newest, std::int64_t& late) {
  std::vector<Sample> kept;
  kept.reserve(samples.size());
  for (auto& s : samples) {
    if (newest != kNoTime && s.t < newest) {
      ++late;
      continue;
    }
    newest = s.t;
    kept.push_back(std::move(s));
  }
  samples.swap(kept);
  return samples.size();
}

}  // namespace

void LiveSource::Counts::add(const Counts& o) {
  sessions += o.sessions;
  messages += o.messages;
  seq_gaps += o.seq_gaps;
  reordered += o.reordered;
  before_hello += o.before_hello;
  overflows += o.overflows;
  unknown_object_rows += o.unknown_object_rows;
  ended_by_idle += o.ended_by_idle;
  for (const auto& [k, v] : o.samples) samples[k] += v;
  for (const auto& [k, v] : o.late) late[k] += v;
  for (const auto& [k, v] : o.malformed) malformed[k] += v;
}

void LiveSource::request_stop() { g_stop_requested.store(true); }
void LiveSource::reset_stop() { g_stop_requested.store(false); }

LiveSource::LiveSource(const Params& p)
    : listen_(p.required("listen")),
      security_(p, LinkSecurity::Role::kServer, "live_source", listen_),
      idle_s_(p.real("idle_s", 10.0)),
      queue_max_(static_cast<std::size_t>(p.integer("queue", 4096))),
      max_bytes_(static_cast<std::size_t>(p.real("max_message_mb", 16.0) * (1 << 20))),
      max_streams_(static_cast<std::size_t>(p.integer("max_streams", 1024))),
      counters_file_(p.str("counters")),
      progress_s_(p.real("progress_s", 0.0)),
      duration_s_(p.real("duration_s", 0.0)),
      stop_after_(p.integer("stop_after", 0)) {
  p.check_all_used("live_source");
  if (idle_s_ <= 0) throw ConfigError(fmt::format("live_source: idle_s={} must be positive", idle_s_));
  if (queue_max_ < 1) throw ConfigError("live_source: queue must be at least 1");
  if (max_bytes_ < 1024) throw ConfigError("live_source: max_message_mb is too small");
  if (max_streams_ < 1) throw ConfigError("live_source: max_streams must be at least 1");
  // Bind here, so a bad endpoint is a configuration error before the graph runs, and a client
  // that connects as soon as this returns is heard.
  std::promise<std::string> bound;
  auto ready = bound.get_future();
  thread_ = std::thread([this, b = std::move(bound)]() mutable {
    zmq::context_t ctx(1);
    zmq::socket_t sock(ctx, zmq::socket_type::pull);
    sock.set(zmq::sockopt::rcvtimeo, 50);
    sock.set(zmq::sockopt::linger, 0);
    sock.set(zmq::sockopt::rcvhwm, 100000);
    // Past 4 × the limit ZeroMQ refuses the message itself; up to there it is counted.
    sock.set(zmq::sockopt::maxmsgsize, static_cast<int64_t>(4 * max_bytes_));
    security_.apply(sock);
    std::unique_ptr<CurveGuard> guard;  // before the socket binds; destroyed before it closes
    try {
      guard = guard_if_server(ctx, sock, security_, fmt::format("live_source {}", listen_));
      sock.bind(listen_);
      // Set here, not by the constructor after ready.get(): run() below reads it as soon as a
      // client says hello (a data race TSan found).
      bound_ = sock.get(zmq::sockopt::last_endpoint);
      b.set_value(bound_);
    } catch (const std::exception& e) {  // zmq::error_t, or the CURVE guard's own setup
      b.set_value(std::string("error: ") + e.what());
      return;
    }
    sock_ = &sock;
    run();
    sock_ = nullptr;
  });
  std::string ep = ready.get();
  if (ep.rfind("error: ", 0) == 0) {
    thread_.join();
    throw ConfigError(fmt::format("live_source: cannot bind {} ({})", listen_, ep.substr(7)));
  }
  spdlog::info("live_source: listening on {} (idle timeout {} s)", bound_, idle_s_);
}

LiveSource::~LiveSource() {
  {
    std::lock_guard<std::mutex> lock(m_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

std::string LiveSource::bound_endpoint() const {
  std::lock_guard<std::mutex> lock(m_);
  return bound_;
}

std::map<std::string, LiveSource::Counts> LiveSource::counts() const {
  std::lock_guard<std::mutex> lock(m_);
  std::map<std::string, Counts> out;
  for (const auto& [id, st] : streams_) {
    Counts c = st.closed;
    if (st.session.open) c.add(st.session.counts);
    out[id] = c;
  }
  if (unidentified_.messages > 0) out[kUnidentified] = unidentified_;
  return out;
}

void LiveSource::run() {
  const auto t0 = std::chrono::steady_clock::now();
  auto last_progress = t0, last_summary = t0;
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(m_);
      if (stop_) break;
    }
    if (g_stop_requested.load()) break;
    const auto now = std::chrono::steady_clock::now();
    if (duration_s_ > 0 && std::chrono::duration<double>(now - t0).count() >= duration_s_) break;

    zmq::message_t msg;
    bool got = false;
    try {
      got = sock_->recv(msg, zmq::recv_flags::none).has_value();
    } catch (const zmq::error_t& e) {
      if (e.num() != EINTR) spdlog::error("live_source {}: receive failed: {}", bound_, e.what());
      continue;
    }
    if (got) {
      const TimeNs wall_in = live::wall_clock_ns();
      bool multi = msg.more();
      std::string bytes(static_cast<const char*>(msg.data()), msg.size());
      while (msg.more()) {  // the rest of a multi-frame message goes with it
        zmq::message_t part;
        if (!sock_->recv(part, zmq::recv_flags::none)) break;
        msg.swap(part);
      }
      handle(bytes, multi, wall_in);
    }
    // Idle sessions end as if by bye.
    {
      std::lock_guard<std::mutex> lock(m_);
      const auto t = std::chrono::steady_clock::now();
      for (auto& [id, st] : streams_)
        if (st.session.open && std::chrono::duration<double>(t - st.session.last_message).count() > idle_s_) {
          spdlog::warn("live_source: stream {} sent nothing for {} s; ended", id, idle_s_);
          close_session(id, st, live::wall_clock_ns(), true);
        }
      if (stop_after_ > 0 && sessions_ended_ >= stop_after_) {
        bool any_open = false;
        for (const auto& [id, st] : streams_) any_open = any_open || st.session.open;
        if (!any_open) break;
      }
    }
    if (progress_s_ > 0 && std::chrono::duration<double>(now - last_progress).count() >= progress_s_) {
      progress(false);
      last_progress = now;
    }
    // The counters file is kept current, so a killed session leaves its counters too.
    if (!counters_file_.empty() && std::chrono::duration<double>(now - last_summary).count() >= 10) {
      write_summary(false);
      last_summary = now;
    }
  }
  {
    std::lock_guard<std::mutex> lock(m_);
    for (auto& [id, st] : streams_)
      if (st.session.open) close_session(id, st, live::wall_clock_ns(), false);
  }
  if (progress_s_ > 0) progress(true);
  write_summary(true);
  std::lock_guard<std::mutex> lock(m_);
  done_ = true;
  cv_.notify_all();
}

void LiveSource::count_malformed(const std::string& stream, const std::string& kind, const std::string& what,
                                 long long seq) {
  Counts* c = &unidentified_;
  if (!stream.empty()) {
    if (!known_stream(stream)) return;  // counted there, once, as too_many_streams
    StreamState& st = streams_[stream];
    c = st.session.open ? &st.session.counts : &st.closed;
  }
  ++c->messages;
  ++c->malformed[kind];
  // Logged at most a few times per stream and kind, so a broken client cannot flood the log.
  if (c->malformed[kind] <= 3)
    spdlog::warn("live_source: stream {} seq {}: malformed ({}): {}", stream.empty() ? kUnidentified : stream, seq,
                 kind, what);
}

void LiveSource::handle(const std::string& bytes, bool multi_frame, TimeNs wall_in) {
  std::lock_guard<std::mutex> lock(m_);
  ++messages_total_;
  if (multi_frame || bytes.size() > max_bytes_) {
    auto [stream, seq] = identify(bytes);
    count_malformed(stream, multi_frame ? "multi_frame" : "oversized",
                    multi_frame ? "a message must be one frame"
                                : fmt::format("{} bytes, over the {} byte limit", bytes.size(), max_bytes_),
                    seq);
    return;
  }
  live::Message m;
  try {
    m = live::decode(bytes);
  } catch (const live::Malformed& e) {
    count_malformed(e.stream, e.kind, e.what(), e.seq);
    return;
  }
  handle_message(std::move(m), wall_in);
}

void LiveSource::open_session(const std::string& id, StreamState& st, const live::Hello& h, std::uint64_t seq,
                              TimeNs wall_in) {
  Session& s = st.session;
  s = Session{};
  s.open = true;
  s.sid = next_sid_++;
  s.last_seq = seq;
  s.last_message = std::chrono::steady_clock::now();
  s.counts.sessions = 1;
  s.counts.messages = 1;
  if (seq > 0) s.counts.seq_gaps += static_cast<std::int64_t>(seq);

  StreamInfo info;
  info.dataset = h.dataset;
  info.recording = id;
  info.source = "live " + bound_;
  info.world_up = h.world_up;
  info.device_T_gaze = h.has_device_T_cpf ? h.device_T_cpf : aria::default_device_T_cpf();
  if (h.has_list) {
    for (const auto& t : h.has) {
      if (t == "pose") info.has_pose = true;
      else if (t == "gaze") info.has_gaze = true;
      else if (t == "hands") info.has_hands = true;
      else if (t == "objects" || t == "object_info") info.has_objects = true;
      else if (t == "body") info.has_body = true;
      else if (t == "event") info.has_events = true;
    }
  } else {
    info.has_pose = info.has_gaze = info.has_hands = true;  // Aria Gen 2's live streams
  }
  info.notes = fmt::format("live session {} of stream {} from device \"{}\"", s.sid, id, h.device);
  spdlog::info("live_source: stream {} joined (session {}, dataset {}, device {})", id, s.sid, h.dataset, h.device);
  Envelope e = make_envelope(s.sid, 0, 0, std::move(info));
  e.header.t_emit = wall_in;
  push(std::move(e), st, false);
}

void LiveSource::close_session(const std::string& id, StreamState& st, TimeNs wall_in, bool idle) {
  Session& s = st.session;
  if (!s.open) return;
  if (idle) s.counts.ended_by_idle = 1;
  EndOfStream eos;
  eos.recording = id;
  const Counts& c = s.counts;
  auto put = [&](const std::string& k, std::int64_t v) { eos.counters["live_source." + k] = v; };
  put("messages", c.messages);
  put("seq_gaps", c.seq_gaps);
  put("overflows", c.overflows);
  if (c.reordered) put("reordered", c.reordered);
  if (c.unknown_object_rows) put("unknown_object_rows", c.unknown_object_rows);
  if (c.ended_by_idle) put("ended_by_idle", 1);
  for (const auto& [k, v] : c.samples) put("samples_" + k, v);
  for (const auto& [k, v] : c.late) put("late_" + k, v);
  for (const auto& [k, v] : c.malformed) put("malformed_" + k, v);
  Envelope e = make_envelope(s.sid, 0, s.newest_any, std::move(eos));
  e.header.t_emit = wall_in;
  push(std::move(e), st, false);
  spdlog::info("live_source: stream {} left (session {}, {} messages, {}{})", id, s.sid, c.messages,
               idle ? "idle timeout" : "bye or end", c.seq_gaps ? fmt::format(", {} seq gaps", c.seq_gaps) : "");
  st.closed.add(s.counts);
  s.open = false;
  ++sessions_ended_;
}

void LiveSource::push(Envelope e, StreamState& st, bool droppable) {
  if (droppable && queue_.size() >= queue_max_) {
    ++st.session.counts.overflows;
    return;
  }
  queue_.push_back(std::move(e));
  cv_.notify_all();
}

bool LiveSource::known_stream(const std::string& stream) {
  if (streams_.count(stream) || streams_.size() < max_streams_) return true;
  // Every stream keeps its counters for the run, so their number is bounded: a client that
  // invents stream ids cannot grow the receiver without end.
  ++unidentified_.messages;
  if (++unidentified_.malformed["too_many_streams"] <= 3)
    spdlog::warn("live_source: stream {}: refused, {} streams already (max_streams)", stream.substr(0, 80),
                 max_streams_);
  return false;
}

void LiveSource::handle_message(live::Message m, TimeNs wall_in) {
  if (!known_stream(m.stream)) return;
  StreamState& st = streams_[m.stream];
  Session& s = st.session;
  const auto* hello = std::get_if<live::Hello>(&m.body);
  if (hello) {
    if (s.open && m.seq != 0) {
      count_malformed(m.stream, "bad_value", fmt::format("hello with seq {} in an open session", m.seq),
                      static_cast<long long>(m.seq));
      return;
    }
    if (s.open) close_session(m.stream, st, wall_in, false);  // a new session of the same stream
    open_session(m.stream, st, *hello, m.seq, wall_in);
    return;
  }
  if (!s.open) {
    ++st.closed.messages;
    if (++st.closed.before_hello <= 3)
      spdlog::warn("live_source: stream {} seq {}: {} before its hello; dropped", m.stream, m.seq,
                   live::type_name(m.body));
    return;
  }
  Counts& c = s.counts;
  ++c.messages;
  s.last_message = std::chrono::steady_clock::now();
  if (m.seq > s.last_seq) {
    c.seq_gaps += static_cast<std::int64_t>(m.seq - s.last_seq - 1);
    s.last_seq = m.seq;
  } else {
    ++c.reordered;  // its samples still count, unless they are late
  }
  const std::string type = live::type_name(m.body);
  auto emit = [&](auto&& body, TimeNs t, bool droppable) {
    Envelope e = make_envelope(s.sid, 0, t, std::forward<decltype(body)>(body));
    e.header.t_emit = wall_in;
    push(std::move(e), st, droppable);
  };
  auto samples = [&](auto& batch) {
    TimeNs& newest = s.newest.try_emplace(type, kNoTime).first->second;
    std::int64_t& late = c.late[type];
    const std::size_t n = drop_late(batch.samples, newest, late);
    if (late == 0) c.late.erase(type);
    c.samples[type] += static_cast<std::int64_t>(n);
    samples_total_ += static_cast<std::int64_t>(n);
    if (n == 0) return;
    s.newest_any = std::max(s.newest_any, batch.samples.back().t);
    const TimeNs t = batch.samples.front().t;
    emit(std::move(batch), t, true);
  };
  std::visit(
      [&](auto& body) {
        using T = std::decay_t<decltype(body)>;
        if constexpr (std::is_same_v<T, live::Bye>) {
          close_session(m.stream, st, wall_in, false);
        } else if constexpr (std::is_same_v<T, ObjectInfo>) {
          s.objects.insert(body.uid);
          ++c.samples[type];
          emit(ObjectInfoBatch{{std::move(body)}}, s.newest_any, false);
        } else if constexpr (std::is_same_v<T, Event>) {
          ++c.samples[type];
          const TimeNs t = body.t_event;
          emit(EventBatch{{std::move(body)}}, t, false);
        } else if constexpr (std::is_same_v<T, ObjectStateBatch>) {
          std::vector<ObjectState> known;
          for (auto& r : body.samples) {
            if (s.objects.count(r.uid)) known.push_back(std::move(r));
            else ++c.unknown_object_rows;
          }
          body.samples.swap(known);
          samples(body);
        } else if constexpr (!std::is_same_v<T, live::Hello>) {
          samples(body);
        }
      },
      m.body);
}

bool LiveSource::next(Envelope& out) {
  std::unique_lock<std::mutex> lock(m_);
  cv_.wait(lock, [&] { return !queue_.empty() || done_; });
  if (queue_.empty()) return false;
  out = std::move(queue_.front());
  queue_.pop_front();
  return true;
}

void LiveSource::progress(bool last) {
  std::string line;
  {
    std::lock_guard<std::mutex> lock(m_);
    int open = 0;
    Counts all;
    for (const auto& [id, st] : streams_) {
      open += st.session.open;
      all.add(st.closed);
      if (st.session.open) all.add(st.session.counts);
    }
    const auto now = std::chrono::steady_clock::now();
    const double dt = std::max(1e-3, std::chrono::duration<double>(now - prev_t_).count());
    std::int64_t late = 0, malformed = unidentified_.messages;
    for (const auto& [k, v] : all.late) late += v;
    for (const auto& [k, v] : all.malformed) malformed += v;
    const double lag_ms = queue_.empty() ? 0.0 : (live::wall_clock_ns() - queue_.front().header.t_emit) * 1e-6;
    line = fmt::format("live: {} streams open, {} ended; {:.0f} msg/s, {:.0f} samples/s; drops: {} seq gaps, {} late, "
                       "{} malformed, {} overflows; lag {} queued, {:.0f} ms",
                       open, sessions_ended_, (messages_total_ - prev_messages_) / dt,
                       (samples_total_ - prev_samples_) / dt, all.seq_gaps, late, malformed, all.overflows,
                       queue_.size(), lag_ms);
    prev_messages_ = messages_total_;
    prev_samples_ = samples_total_;
    prev_t_ = now;
  }
  if (::isatty(2)) std::fprintf(stderr, "\r%s\033[K%s", line.c_str(), last ? "\n" : "");
  else std::fprintf(stderr, "progress: %s\n", line.c_str());
  std::fflush(stderr);
}

void LiveSource::write_summary(bool log_table) {
  auto all = counts();
  nlohmann::json j;
  j["endpoint"] = bound_;
  auto& streams = j["streams"];
  streams = nlohmann::json::object();
  std::string table = "stream | sessions | messages | samples | seq gaps | late | malformed | overflows\n";
  for (const auto& [id, c] : all) {
    std::int64_t samples = 0, late = 0, malformed = 0;
    for (const auto& [k, v] : c.samples) samples += v;
    for (const auto& [k, v] : c.late) late += v;
    for (const auto& [k, v] : c.malformed) malformed += v;
    streams[id] = {{"sessions", c.sessions},     {"messages", c.messages},   {"samples", c.samples},
                   {"seq_gaps", c.seq_gaps},     {"reordered", c.reordered}, {"late", c.late},
                   {"malformed", c.malformed},   {"overflows", c.overflows}, {"before_hello", c.before_hello},
                   {"unknown_object_rows", c.unknown_object_rows},           {"ended_by_idle", c.ended_by_idle}};
    table += fmt::format("{} | {} | {} | {} | {} | {} | {} | {}\n", id, c.sessions, c.messages, samples, c.seq_gaps,
                         late, malformed, c.overflows);
  }
  if (log_table) spdlog::info("live_source: per-stream counters\n{}", table);
  if (counters_file_.empty()) return;
  try {
    write_file_atomic(counters_file_, j.dump(2) + "\n");
  } catch (const std::exception& e) {
    spdlog::error("live_source: cannot write {}: {}", counters_file_, e.what());
  }
}

}  // namespace pr
