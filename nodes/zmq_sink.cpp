#include "nodes/zmq_sink.hpp"

#include <chrono>
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <zmq.hpp>

namespace pr {

ZmqSink::ZmqSink(const Params& p)
    : endpoint_(p.required("endpoint")),
      bind_(p.flag("bind", false)),
      hwm_(static_cast<int>(p.integer("hwm", 64))),
      timeout_s_(p.real("timeout_s", 30.0)) {
  if (hwm_ < 1) throw ConfigError("zmq_sink: hwm must be at least 1");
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

void ZmqSink::process(const Envelope& in, Emitter&) {
  {
    std::lock_guard<std::mutex> lock(m_);
    if (failed_) {
      ++dropped_;
      return;
    }
  }
  enqueue(encode(in));
}

void ZmqSink::run() {
  zmq::context_t ctx(1);
  zmq::socket_t sock(ctx, zmq::socket_type::push);
  sock.set(zmq::sockopt::sndhwm, hwm_);
  sock.set(zmq::sockopt::immediate, 1);  // queue nothing for a peer that is not there
  sock.set(zmq::sockopt::sndtimeo, 200);
  sock.set(zmq::sockopt::linger, static_cast<int>(timeout_s_ * 1000));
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
  for (;;) {
    EncodedEnvelope m;
    {
      std::unique_lock<std::mutex> lock(m_);
      cv_.wait(lock, [&] { return !queue_.empty() || closing_; });
      if (queue_.empty()) break;
      m = std::move(queue_.front());
      queue_.pop_front();
      cv_.notify_all();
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
    ++sent_;
  }
}

void ZmqSink::finish(Emitter&) {
  if (finished_) return;
  finished_ = true;
  enqueue(encode(make_envelope(0, 0, 0, EndOfStream{"", true, {}})));
  {
    std::lock_guard<std::mutex> lock(m_);
    closing_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();  // linger delivers what is still queued in ZeroMQ
  if (failed_)
    throw std::runtime_error(fmt::format("{} ({} messages sent, {} not delivered)", failure_, sent_, dropped_));
  spdlog::info("zmq_sink {}: {} messages sent", endpoint_, sent_);
}

}  // namespace pr
