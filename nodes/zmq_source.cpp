#include "nodes/zmq_source.hpp"

#include <algorithm>
#include <chrono>
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <zmq.hpp>
#include <zmq_addon.hpp>

#include "messages/codec.hpp"

namespace pr {

ZmqSource::ZmqSource(const Params& p)
    : endpoint_(p.required("endpoint")),
      security_(p, LinkSecurity::Role::kServer, "zmq_source", endpoint_),
      bind_(p.flag("bind", true)),
      hwm_(static_cast<int>(p.integer("hwm", 64))),
      timeout_s_(p.real("timeout_s", 60.0)),
      producers_(static_cast<int>(p.integer("producers", 1))),
      peer_timeout_s_(p.real("peer_timeout_s", 10.0)),
      max_bytes_(static_cast<std::size_t>(p.real("max_message_mb", 64.0) * (1 << 20))) {
  if (hwm_ < 1 || producers_ < 1) throw ConfigError("zmq_source: hwm and producers must be at least 1");
  if (!(peer_timeout_s_ > 0)) throw ConfigError("zmq_source: peer_timeout_s must be positive");
  p.check_all_used("zmq_source");
  thread_ = std::thread([this] { run(); });
}

ZmqSource::~ZmqSource() {
  {
    std::lock_guard<std::mutex> lock(m_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void ZmqSource::deliver(Envelope e) {
  {
    std::unique_lock<std::mutex> lock(m_);
    cv_.wait(lock, [&] { return queue_.size() < static_cast<std::size_t>(hwm_) || stop_; });
    queue_.push_back(std::move(e));
  }
  cv_.notify_all();
  // Time spent waiting for the graph is not time spent listening (peer_timeout_s).
  tick_ = std::chrono::steady_clock::now();
}

void ZmqSource::report(const std::string& where, const std::string& what, bool fatal) {
  spdlog::error("zmq_source {}: {}: {}", endpoint_, where, what);
  deliver(make_envelope(0, 0, 0, ErrorReport{"zmq_source", fmt::format("{} {}", endpoint_, where), what, fatal}));
}

std::string ZmqSource::label(const Sender& s) const {
  if (s.host.empty()) return s.name;
  return fmt::format("{} ({}:{})", s.name, s.host, s.pid);
}

ZmqSource::Sender& ZmqSource::sender_for(std::uint64_t link) {
  auto it = senders_.find(link);
  if (it != senders_.end()) return it->second;
  Sender& s = senders_[link];
  s.name = link ? fmt::format("link {:016x}", link) : "anonymous sender";
  s.last_heard = listening_;
  if (static_cast<int>(senders_.size()) == producers_ + 1)
    spdlog::warn("zmq_source {}: more senders than producers={}; every sender seen is waited for", endpoint_, producers_);
  return s;
}

StreamId ZmqSource::remap(std::uint64_t link, StreamId stream) {
  if (stream == 0) return 0;
  const auto key = std::make_pair(link, stream);
  if (auto it = remap_.find(key); it != remap_.end()) return it->second;
  StreamId id = stream;
  if (used_streams_.count(id)) {
    while (used_streams_.count(next_fresh_)) ++next_fresh_;
    id = next_fresh_++;
  }
  used_streams_.insert(id);
  remap_[key] = id;
  return id;
}

std::string ZmqSource::death_notice(const Sender& s, double silent_s) const {
  std::string last = s.any ? fmt::format("its stream {}:seq {}", s.last_stream, s.last_seq) : "none (only its hello)";
  std::string open;
  for (const auto& [stream, rec] : s.open) open += fmt::format("{}{} (its stream {})", open.empty() ? "" : ", ", rec, stream);
  if (open.empty()) open = "none";
  return fmt::format("sent nothing for {:.1f} s (heartbeat every {:g} s, no end of link): taken for dead; "
                     "last message: {}; {} messages and {} complete recordings received from it; recordings begun "
                     "and not ended: {}; {} of {} senders had ended; the link ends without waiting for it",
                     silent_s, s.heartbeat_s, last, s.messages, s.recordings_ended, open, ended_, producers_);
}

void ZmqSource::run() {
  zmq::context_t ctx(1);
  zmq::socket_t sock(ctx, zmq::socket_type::pull);
  sock.set(zmq::sockopt::rcvhwm, hwm_);
  sock.set(zmq::sockopt::rcvtimeo, 200);
  sock.set(zmq::sockopt::linger, 0);
  sock.set(zmq::sockopt::maxmsgsize, static_cast<int64_t>(max_bytes_ + 4096));
  security_.apply(sock);
  std::unique_ptr<CurveGuard> guard;  // before the socket binds; destroyed before it closes
  try {
    guard = guard_if_server(ctx, sock, security_, fmt::format("zmq_source {}", endpoint_));
    if (bind_) sock.bind(endpoint_);
    else sock.connect(endpoint_);
  } catch (const std::exception& e) {  // zmq::error_t, or the CURVE guard's own setup
    report("setup", fmt::format("cannot {} ({})", bind_ ? "bind" : "connect", e.what()), true);
    std::lock_guard<std::mutex> lock(m_);
    done_ = true;
    cv_.notify_all();
    return;
  }
  using clock = std::chrono::steady_clock;
  auto last_message = clock::now();
  tick_ = clock::now();
  int dead = 0;
  auto all_done = [&] {
    if (ended_ < producers_) return false;
    for (const auto& [id, s] : senders_)
      if (!s.ended) return false;
    return true;
  };
  while (!all_done()) {
    {
      std::lock_guard<std::mutex> lock(m_);
      if (stop_) break;
    }
    // Before the next receive, so a sender's message that just arrived has counted.
    for (auto& [id, s] : senders_) {
      const double silent = listening_ - s.last_heard;
      if (s.ended || s.dead || s.heartbeat_s <= 0 || silent <= peer_timeout_s_) continue;
      s.dead = true;
      ++dead;
      report(fmt::format("sender {}", label(s)), death_notice(s, silent), true);
    }
    if (dead) break;
    std::vector<zmq::message_t> frames;
    zmq::recv_result_t r;
    try {
      r = zmq::recv_multipart(sock, std::back_inserter(frames));
    } catch (const zmq::error_t& e) {
      report("receive", e.what(), true);
      break;
    }
    // The listening clock: wall time, less waits for the graph, at most 1 s per turn (a receiver
    // that was itself starved of CPU does not take its senders for dead).
    const auto now = clock::now();
    listening_ += std::min(1.0, std::chrono::duration<double>(now - tick_).count());
    tick_ = now;
    if (!r) {
      double idle = std::chrono::duration<double>(clock::now() - last_message).count();
      if (idle > timeout_s_) {
        std::string seen;
        for (const auto& [id, s] : senders_) seen += fmt::format("{}{} ({})", seen.empty() ? "" : ", ", s.name, s.ended ? "ended" : "open");
        const int never = std::max(0, producers_ - static_cast<int>(senders_.size()));
        report("link", fmt::format("no message for {:g} s; giving up ({} of {} senders ended; seen: {}{}; {} messages received)",
                                   timeout_s_, ended_, producers_, seen.empty() ? "none" : seen,
                                   never ? fmt::format("; {} never connected", never) : "", received_),
               ended_ < producers_);
        break;
      }
      continue;
    }
    last_message = clock::now();
    const std::int64_t n = ++received_;
    if (frames.size() != 2) {
      report(fmt::format("message #{}", n), fmt::format("expected 2 frames [header][payload], got {}", frames.size()));
      continue;
    }
    std::string_view header(static_cast<const char*>(frames[0].data()), frames[0].size());
    std::string_view payload(static_cast<const char*>(frames[1].data()), frames[1].size());
    Header h;
    std::uint64_t link = 0;
    try {
      h = decode_header(header, link);
    } catch (const DecodeError& e) {
      report(fmt::format("message #{}", n), fmt::format("corrupt header: {}", e.what()));
      continue;
    }
    Sender& s = sender_for(link);
    s.last_heard = listening_;
    const std::string who = link ? fmt::format("sender {} ", s.name) : std::string();

    if (is_link_control(h.type)) {
      LinkControl c;
      try {
        c = decode_link_control(payload);
      } catch (const DecodeError& e) {
        report(fmt::format("{}control message #{}", who, n), fmt::format("corrupt: {}", e.what()));
        continue;
      }
      if (h.type == kLinkHello && !s.hello) {
        s.hello = true;
        if (!c.name.empty()) s.name = c.name;
        s.host = c.host;
        s.pid = c.pid;
        s.heartbeat_s = c.heartbeat_s;
        for (const auto& [id, other] : senders_)
          if (id != link && other.name == s.name)
            spdlog::warn("zmq_source {}: two senders are named {} (give each its own --sender-name)", endpoint_, s.name);
        spdlog::info("zmq_source {}: sender {} connected ({} of {} senders seen)", endpoint_, label(s), senders_.size(),
                     producers_);
        if (s.heartbeat_s >= peer_timeout_s_)
          spdlog::warn("zmq_source {}: {} sends a heartbeat every {:g} s, not less than peer_timeout_s = {:g} s",
                       endpoint_, s.name, s.heartbeat_s, peer_timeout_s_);
      }
      continue;
    }

    // The end of a link: a control envelope, outside the stream's sequence.
    if (h.type == static_cast<std::uint16_t>(MsgType::kEndOfStream) && h.stream == 0) {
      try {
        Envelope e = decode(header, payload, max_bytes_);
        if (const auto* eos = e.get<EndOfStream>(); eos && eos->end_of_link) {
          ++ended_;
          s.ended = true;
          spdlog::info("zmq_source {}: end of link from {} ({} of {} senders, {} messages)", endpoint_, s.name, ended_,
                       producers_, s.messages);
          if (auto it = eos->counters.find("sent"); it != eos->counters.end() && it->second != s.messages)
            report(fmt::format("{}end of link", who),
                   fmt::format("it sent {} messages, {} arrived ({} lost)", it->second, s.messages, it->second - s.messages));
          continue;
        }
      } catch (const DecodeError& e) {
        report(fmt::format("{}stream 0:seq {}", who, h.seq), fmt::format("corrupt message: {}", e.what()));
        continue;
      }
    }

    ++s.messages;
    const std::string where = fmt::format("{}stream {}:seq {}", who, h.stream, h.seq);
    // Sequence check first, so a corrupt payload still advances the stream's count.
    auto it = s.last_seq_by_stream.find(h.stream);
    bool dup = false;
    if (it != s.last_seq_by_stream.end()) {
      if (h.seq <= it->second) dup = true;
      else if (h.seq != it->second + 1)
        report(where, fmt::format("sequence gap: expected seq {}, got {} ({} messages lost)", it->second + 1, h.seq,
                                  h.seq - it->second - 1));
    } else if (h.seq != 0) {
      report(where, fmt::format("stream starts at seq {}, not 0 ({} messages lost)", h.seq, h.seq));
    }
    if (dup) {
      report(where, fmt::format("duplicate or out-of-order message (last seq {}), dropped", it->second));
      continue;
    }
    s.last_seq_by_stream[h.stream] = h.seq;
    s.any = true;
    s.last_stream = h.stream;
    s.last_seq = h.seq;
    try {
      Envelope e = decode(header, payload, max_bytes_);
      if (const auto* info = e.get<StreamInfo>()) {
        s.open[h.stream] = info->dataset + "/" + info->recording;
        spdlog::debug("zmq_source {}: {}begins {}", endpoint_, who, s.open[h.stream]);
      } else if (const auto* eos = e.get<EndOfStream>(); eos && h.stream != 0) {
        if (s.open.erase(h.stream)) ++s.recordings_ended;
      }
      e.header.stream = remap(link, h.stream);
      deliver(std::move(e));
    } catch (const DecodeError& e) {
      report(where, fmt::format("corrupt message: {}", e.what()));
    }
  }
  int ended_senders = 0;
  for (const auto& [id, s] : senders_) ended_senders += s.ended;
  std::lock_guard<std::mutex> lock(m_);
  done_ = true;
  cv_.notify_all();
  spdlog::info("zmq_source {}: {} messages received from {} senders ({} ended, {} dead)", endpoint_, received_,
               senders_.size(), ended_senders, dead);
}

bool ZmqSource::next(Envelope& out) {
  std::unique_lock<std::mutex> lock(m_);
  cv_.wait(lock, [&] { return !queue_.empty() || done_; });
  if (queue_.empty()) return false;
  out = std::move(queue_.front());
  queue_.pop_front();
  cv_.notify_all();
  return true;
}

}  // namespace pr
