#include "nodes/zmq_source.hpp"

#include <chrono>
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <zmq.hpp>
#include <zmq_addon.hpp>

#include "messages/codec.hpp"

namespace pr {

ZmqSource::ZmqSource(const Params& p)
    : endpoint_(p.required("endpoint")),
      bind_(p.flag("bind", true)),
      hwm_(static_cast<int>(p.integer("hwm", 64))),
      timeout_s_(p.real("timeout_s", 60.0)),
      producers_(static_cast<int>(p.integer("producers", 1))),
      max_bytes_(static_cast<std::size_t>(p.real("max_message_mb", 64.0) * (1 << 20))) {
  if (hwm_ < 1 || producers_ < 1) throw ConfigError("zmq_source: hwm and producers must be at least 1");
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
  std::unique_lock<std::mutex> lock(m_);
  cv_.wait(lock, [&] { return queue_.size() < static_cast<std::size_t>(hwm_) || stop_; });
  queue_.push_back(std::move(e));
  cv_.notify_all();
}

void ZmqSource::report(const std::string& where, const std::string& what) {
  spdlog::error("zmq_source {}: {}: {}", endpoint_, where, what);
  deliver(make_envelope(0, 0, 0, ErrorReport{"zmq_source", fmt::format("{} {}", endpoint_, where), what, false}));
}

void ZmqSource::run() {
  zmq::context_t ctx(1);
  zmq::socket_t sock(ctx, zmq::socket_type::pull);
  sock.set(zmq::sockopt::rcvhwm, hwm_);
  sock.set(zmq::sockopt::rcvtimeo, 200);
  sock.set(zmq::sockopt::linger, 0);
  sock.set(zmq::sockopt::maxmsgsize, static_cast<int64_t>(max_bytes_ + 4096));
  try {
    if (bind_) sock.bind(endpoint_);
    else sock.connect(endpoint_);
  } catch (const zmq::error_t& e) {
    report("setup", fmt::format("cannot {} ({})", bind_ ? "bind" : "connect", e.what()));
    std::lock_guard<std::mutex> lock(m_);
    done_ = true;
    cv_.notify_all();
    return;
  }
  int ended = 0;
  auto last_message = std::chrono::steady_clock::now();
  while (ended < producers_) {
    {
      std::lock_guard<std::mutex> lock(m_);
      if (stop_) break;
    }
    std::vector<zmq::message_t> frames;
    zmq::recv_result_t r;
    try {
      r = zmq::recv_multipart(sock, std::back_inserter(frames));
    } catch (const zmq::error_t& e) {
      report("receive", e.what());
      break;
    }
    if (!r) {
      double idle = std::chrono::duration<double>(std::chrono::steady_clock::now() - last_message).count();
      if (idle > timeout_s_) {
        report("link", fmt::format("no message for {:.0f} s; giving up ({} of {} senders finished, {} messages received)",
                                   timeout_s_, ended, producers_, received_));
        break;
      }
      continue;
    }
    last_message = std::chrono::steady_clock::now();
    const std::int64_t n = ++received_;
    if (frames.size() != 2) {
      report(fmt::format("message #{}", n), fmt::format("expected 2 frames [header][payload], got {}", frames.size()));
      continue;
    }
    std::string_view header(static_cast<const char*>(frames[0].data()), frames[0].size());
    std::string_view payload(static_cast<const char*>(frames[1].data()), frames[1].size());
    Header h;
    try {
      h = decode_header(header);
    } catch (const DecodeError& e) {
      report(fmt::format("message #{}", n), fmt::format("corrupt header: {}", e.what()));
      continue;
    }
    const std::string where = fmt::format("stream {}:seq {}", h.stream, h.seq);
    // Sequence check first, so a corrupt payload still advances the stream's count.
    auto it = last_seq_.find(h.stream);
    bool dup = false;
    if (it != last_seq_.end()) {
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
    last_seq_[h.stream] = h.seq;
    try {
      Envelope e = decode(header, payload, max_bytes_);
      if (const auto* eos = e.get<EndOfStream>(); eos && eos->end_of_link) {
        ++ended;
        continue;
      }
      deliver(std::move(e));
    } catch (const DecodeError& e) {
      report(where, fmt::format("corrupt message: {}", e.what()));
    }
  }
  std::lock_guard<std::mutex> lock(m_);
  done_ = true;
  cv_.notify_all();
  spdlog::info("zmq_source {}: {} messages received", endpoint_, received_);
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
