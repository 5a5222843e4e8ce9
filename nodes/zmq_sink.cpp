#include "nodes/zmq_sink.hpp"

#include <chrono>
#include <fmt/format.h>
#include <random>
#include <spdlog/spdlog.h>
#include <unistd.h>
#include <zmq.hpp>

namespace pr {

namespace {
std::string host_name() {
  char buf[256] = {};
  if (::gethostname(buf, sizeof buf - 1) != 0 || !buf[0]) return "localhost";
  return buf;
}

std::uint64_t random_link_id() {
  std::random_device rd;
  std::uint64_t id = (static_cast<std::uint64_t>(rd()) << 32) ^ rd();
  id ^= static_cast<std::uint64_t>(::getpid()) << 20;
  id ^= static_cast<std::uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count());
  return id ? id : 1;
}
}  // namespace

ZmqSink::ZmqSink(const Params& p)
    : endpoint_(p.required("endpoint")),
      security_(p, LinkSecurity::Role::kClient, "zmq_sink", endpoint_),
      bind_(p.flag("bind", false)),
      hwm_(static_cast<int>(p.integer("hwm", 64))),
      timeout_s_(p.real("timeout_s", 30.0)),
      name_(p.str("name", fmt::format("{}:{}", host_name(), ::getpid()))),
      heartbeat_s_(p.real("heartbeat_s", 1.0)),
      link_(random_link_id()) {
  if (hwm_ < 1) throw ConfigError("zmq_sink: hwm must be at least 1");
  if (!(heartbeat_s_ >= 0)) throw ConfigError("zmq_sink: heartbeat_s must be >= 0 (0: off)");
  if (name_.empty()) throw ConfigError("zmq_sink: name must not be empty");
  p.check_all_used(type());
  thread_ = std::thread([this] { run(); });
}

ZmqSink::~ZmqSink() {
  {
    std::lock_guard<std::mutex> lock(m_);
    closing_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void ZmqSink::enqueue(EncodedEnvelope m) {
  std::unique_lock<std::mutex> lock(m_);
  cv_.wait(lock, [&] { return queue_.size() < static_cast<std::size_t>(hwm_) || failed_ || closing_; });
  if (failed_) {
    ++dropped_;
    return;
  }
  queue_.push_back(std::move(m));
  cv_.notify_all();
}

void ZmqSink::say_hello() {
  {
    std::lock_guard<std::mutex> lock(m_);
    if (hello_queued_) return;
    hello_queued_ = true;
  }
  LinkControl hello;
  hello.name = name_;
  hello.host = host_name();
  hello.pid = ::getpid();
  hello.heartbeat_s = heartbeat_s_;
  enqueue(encode_link_control(kLinkHello, link_, hello));
}

void ZmqSink::process(const Envelope& in, Emitter&) {
  {
    std::lock_guard<std::mutex> lock(m_);
    if (failed_) {
      ++dropped_;
      return;
    }
  }
  say_hello();
  EncodedEnvelope m = encode(in, link_);
  {
    std::lock_guard<std::mutex> lock(m_);
    ++queued_;
  }
  enqueue(std::move(m));
}

void ZmqSink::run() {
  zmq::context_t ctx(1);
  zmq::socket_t sock(ctx, zmq::socket_type::push);
  sock.set(zmq::sockopt::sndhwm, hwm_);
  sock.set(zmq::sockopt::immediate, 1);  // queue nothing for a peer that is not there
  sock.set(zmq::sockopt::sndtimeo, 200);
  sock.set(zmq::sockopt::linger, static_cast<int>(timeout_s_ * 1000));
  security_.apply(sock);
  try {
    if (bind_) sock.bind(endpoint_);
    else sock.connect(endpoint_);
  } catch (const zmq::error_t& e) {
    std::lock_guard<std::mutex> lock(m_);
    failed_ = true;
    failure_ = fmt::format("zmq_sink {}: cannot {} ({})", endpoint_, bind_ ? "bind" : "connect", e.what());
    cv_.notify_all();
    return;
  }
  using clock = std::chrono::steady_clock;
  bool any_sent = false;  // heartbeats only after the hello
  auto last_send = clock::now();
  const auto beat = std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(heartbeat_s_));
  for (;;) {
    EncodedEnvelope m;
    bool heartbeat = false;
    {
      std::unique_lock<std::mutex> lock(m_);
      auto ready = [&] { return !queue_.empty() || closing_; };
      if (any_sent && heartbeat_s_ > 0) heartbeat = !cv_.wait_until(lock, last_send + beat, ready);
      else cv_.wait(lock, ready);
      if (!heartbeat) {
        if (queue_.empty()) break;
        m = std::move(queue_.front());
        queue_.pop_front();
        cv_.notify_all();
      } else {
        LinkControl c;
        c.sent = sent_;
        m = encode_link_control(kLinkHeartbeat, link_, c);
      }
    }
    if (heartbeat) {
      // Never blocks: a full pipe means the receiver has data of ours to read anyway.
      try {
        if (sock.send(zmq::buffer(m.header), zmq::send_flags::sndmore | zmq::send_flags::dontwait)) {
          sock.send(zmq::buffer(m.payload), zmq::send_flags::none);
          std::lock_guard<std::mutex> lock(m_);
          ++heartbeats_;
        }
      } catch (const zmq::error_t& e) {
        spdlog::debug("zmq_sink {}: heartbeat not sent ({})", endpoint_, e.what());
      }
      last_send = clock::now();
      continue;
    }
    // Blocking sends that time out in short slices, so a vanished peer is noticed after timeout_s.
    auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s_);
    bool ok = false;
    for (;;) {
      try {
        if (sock.send(zmq::buffer(m.header), zmq::send_flags::sndmore)) {
          sock.send(zmq::buffer(m.payload), zmq::send_flags::none);  // the second frame follows atomically
          ok = true;
          break;
        }
      } catch (const zmq::error_t& e) {
        std::lock_guard<std::mutex> lock(m_);
        failed_ = true;
        failure_ = fmt::format("zmq_sink {}: send failed ({})", endpoint_, e.what());
        break;
      }
      if (std::chrono::steady_clock::now() > deadline) {
        std::lock_guard<std::mutex> lock(m_);
        failed_ = true;
        failure_ = fmt::format("zmq_sink {}: peer unreachable — nothing accepted for {:.0f} s (after {} messages)",
                               endpoint_, timeout_s_, sent_);
        break;
      }
    }
    std::lock_guard<std::mutex> lock(m_);
    if (!ok) {
      dropped_ += 1 + static_cast<std::int64_t>(queue_.size());
      queue_.clear();
      cv_.notify_all();
      spdlog::error("{}", failure_);
      break;
    }
    last_send = clock::now();
    if (!any_sent) any_sent = true;  // the hello, always first
    else ++sent_;
  }
}

void ZmqSink::finish(Emitter&) {
  if (finished_) return;
  finished_ = true;
  say_hello();  // a graph that sent nothing still introduces itself before its end
  std::int64_t queued = 0;
  {
    std::lock_guard<std::mutex> lock(m_);
    queued = queued_;
  }
  enqueue(encode(make_envelope(0, 0, 0, EndOfStream{"", true, {{"sent", queued}}}), link_));
  {
    std::lock_guard<std::mutex> lock(m_);
    closing_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();  // linger delivers what is still queued in ZeroMQ
  if (failed_)
    throw std::runtime_error(fmt::format("{} ({} messages sent, {} not delivered)", failure_, sent_, dropped_));
  spdlog::info("zmq_sink {}: {} messages sent as {} (and {} heartbeats)", endpoint_, sent_, name_, heartbeats_);
}

}  // namespace pr
