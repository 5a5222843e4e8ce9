#include "nodes/live_publisher.hpp"

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <zmq.hpp>

#include "nodes/io/link_security.hpp"
#include "nodes/live/wall_clock.hpp"
#include "nodes/pipeline.hpp"

namespace pr {

namespace {


nlohmann::ordered_json vec(const Vec3& v) { return nlohmann::ordered_json::array({v.x(), v.y(), v.z()}); }

}  // namespace

LivePublisher::LivePublisher(const Params& p) : jsonl_path_(p.str("jsonl")) {
  const std::string endpoint = p.str("publish");
  const LinkSecurity security(p, LinkSecurity::Role::kServer, "live_publisher", endpoint.empty() ? "inproc://none" : endpoint);
  p.check_all_used(type());
  if (endpoint.empty() && jsonl_path_.empty()) throw ConfigError("live_publisher: give publish=ENDPOINT or jsonl=FILE");
  if (!endpoint.empty()) {
    ctx_ = std::make_unique<zmq::context_t>(1);
    pub_ = std::make_unique<zmq::socket_t>(*ctx_, zmq::socket_type::pub);
    pub_->set(zmq::sockopt::linger, 1000);
    pub_->set(zmq::sockopt::sndhwm, 100000);
    security.apply(*pub_);
    try {
      guard_ = guard_if_server(*ctx_, *pub_, security, fmt::format("live_publisher {}", endpoint));
      pub_->bind(endpoint);
    } catch (const std::exception& e) {  // zmq::error_t, or the CURVE guard's own setup
      throw ConfigError(fmt::format("live_publisher: cannot bind {} ({})", endpoint, e.what()));
    }
    bound_ = pub_->get(zmq::sockopt::last_endpoint);
    spdlog::info("live_publisher: publishing on {}", bound_);
  }
  if (!jsonl_path_.empty()) {
    jsonl_ = std::fopen(jsonl_path_.c_str(), "a");
    if (!jsonl_) throw ConfigError(fmt::format("live_publisher: cannot open {} ({})", jsonl_path_, std::strerror(errno)));
  }
}

LivePublisher::~LivePublisher() {
  if (jsonl_) std::fclose(jsonl_);
  guard_.reset();  // before the socket it watches
  pub_.reset();    // before the context
}

void LivePublisher::send(const std::string& type, nlohmann::ordered_json& item) {
  item["wall_out_ns"] = live::wall_clock_ns();
  if (pub_) {
    const std::vector<std::uint8_t> body = nlohmann::ordered_json::to_msgpack(item);
    try {
      pub_->send(zmq::buffer(type), zmq::send_flags::sndmore | zmq::send_flags::dontwait);
      pub_->send(zmq::buffer(body), zmq::send_flags::dontwait);
    } catch (const zmq::error_t& e) {
      spdlog::warn("live_publisher: send failed: {}", e.what());
    }
  }
  if (jsonl_) {
    // Strings from files or clients that are not UTF-8 are replaced, not fatal.
    const std::string line = item.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace) + "\n";
    if (std::fwrite(line.data(), 1, line.size(), jsonl_) != line.size() || std::fflush(jsonl_) != 0)
      spdlog::error("live_publisher: cannot write {} ({})", jsonl_path_, std::strerror(errno));
  }
}

void LivePublisher::process(const Envelope& in, Emitter& out) {
  const StreamId sid = in.header.stream;
  const TimeNs wall_in = in.header.t_emit != 0 ? in.header.t_emit : live::wall_clock_ns();
  auto base = [&](const char* type, const Event& e) {
    const StreamNames& s = streams_[sid];
    nlohmann::ordered_json j = {{"type", type},
                                {"stream", s.recording.empty() ? fmt::format("{}", sid) : s.recording},
                                {"dataset", s.dataset},
                                {"key", e.key},
                                {"action", to_string(e.action)},
                                {"object", e.object},
                                {"source", e.source},
                                {"t_event_ns", e.t_event}};
    if (e.window_start != kNoTime) j["window_start_ns"] = e.window_start;
    j["wall_in_ns"] = wall_in;
    return j;
  };
  switch (in.type()) {
    case MsgType::kStreamInfo: {
      const auto* info = in.get<StreamInfo>();
      streams_[sid] = {info->recording, info->dataset};
      break;
    }
    case MsgType::kEvent:
      for (const auto& e : in.get<EventBatch>()->events) {
        auto j = base("event", e);
        j["target"] = {{"center", vec(e.target.center)}};
        if (e.target.has_box) j["target"].update({{"min", vec(e.target.min)}, {"max", vec(e.target.max)}});
        send("event", j);
        ++streams_[sid].events;
      }
      break;
    case MsgType::kPrime: {
      const auto* p = in.get<Prime>();
      auto j = base("prime", p->event);
      j.update({{"t_prime_ns", p->t_prime}, {"prime_kind", p->kind}, {"delta_m", p->delta_m}});
      send("prime", j);
      ++streams_[sid].primes;
      break;
    }
    case MsgType::kDiscard: {
      const auto* d = in.get<Discard>();
      auto j = base("discard", d->event);
      j.update({{"stage", d->stage}, {"reason", d->reason}});
      send("discard", j);
      ++streams_[sid].discards;
      break;
    }
    case MsgType::kSequence: {
      const auto* q = in.get<Sequence>();
      auto j = base("sequence", q->event);
      j.update({{"id", q->id},
                {"t_prime_ns", q->t_prime},
                {"first_frame", q->first_frame},
                {"prime_frame", q->prime_frame},
                {"n_frames", q->n_frames},
                {"text", q->text}});
      send("sequence", j);
      ++streams_[sid].sequences;
      break;
    }
    case MsgType::kEndOfStream: {
      auto it = streams_.find(sid);
      std::vector<std::pair<std::string, std::int64_t>> counters = {{"events", 0}, {"primes", 0}, {"discards", 0}, {"sequences", 0}};
      if (it != streams_.end()) {
        counters = {{"events", it->second.events}, {"primes", it->second.primes},
                    {"discards", it->second.discards}, {"sequences", it->second.sequences}};
        streams_.erase(it);
      }
      forward_end_of_stream(in, out, type(), counters);
      return;
    }
    default: break;
  }
  out.emit(in);
}

void LivePublisher::finish(Emitter&) {
  if (jsonl_) std::fflush(jsonl_);
}

}  // namespace pr
