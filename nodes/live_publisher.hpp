#pragma once
// live_publisher — results as they happen: every event, prime, discard and finished sequence as
// one item, published on a ZeroMQ PUB socket and/or appended to a JSON-lines file, the moment it
// reaches this node. The item schema is docs/live-output.md (a msgpack map; the same keys in JSON).
//
// Input:  StreamInfo (stream names), EventBatch, Prime, Discard, Sequence; everything is forwarded.
// Output (PUB): two frames per item, [type][msgpack map], so a subscriber may filter on the type
//         ("event", "prime", "discard", "sequence"). A PUB socket drops for slow subscribers; the
//         JSON lines file gets every item (flushed per line).
// Each item: type, stream (the live stream id / recording), dataset, key, action, object, source,
//         t_event_ns, window_start_ns, wall_in_ns (when the decisive input entered the graph:
//         Header::t_emit, or now offline), wall_out_ns (when the item was sent), plus per type:
//         event: target {center, min, max}; prime: t_prime_ns, prime_kind, delta_m;
//         discard: stage, reason; sequence: id, t_prime_ns, first_frame, prime_frame, n_frames, text.
// Counters on EndOfStream: live_publisher.{events, primes, discards, sequences}
//
// Parameters: publish = (endpoint to bind, e.g. tcp://*:5561), jsonl = (file; appended), one of
//             them required; curve_key, curve_allow (CURVE server: the subscribers' .pub files),
//             insecure = false (nodes/io/link_security.hpp)
// Example: ... ! prime_detector ! sequence_cutter ! live_publisher publish=tcp://*:5561 jsonl=out.jsonl
#include <cstdio>
#include <memory>
#include <unordered_map>

#include <nlohmann/json.hpp>

#include "nodes/node.hpp"

namespace zmq {
class context_t;
class socket_t;
}  // namespace zmq

namespace pr {
class CurveGuard;

class LivePublisher : public Node {
 public:
  explicit LivePublisher(const Params& p);
  ~LivePublisher() override;
  std::string type() const override { return "live_publisher"; }
  Placement placement() const override { return Placement::kShared; }
  void process(const Envelope& in, Emitter& out) override;
  void finish(Emitter& out) override;

  /// The endpoint actually bound (tcp://*:0 becomes the real port); empty without publish.
  const std::string& bound_endpoint() const { return bound_; }

 private:
  struct StreamNames {
    std::string recording, dataset;
    std::int64_t events = 0, primes = 0, discards = 0, sequences = 0;
  };
  void send(const std::string& type, nlohmann::ordered_json& item);

  std::unique_ptr<zmq::context_t> ctx_;
  std::unique_ptr<zmq::socket_t> pub_;
  std::unique_ptr<CurveGuard> guard_;  // CURVE: the subscribers allowed in (curve_key, curve_allow)
  std::string bound_;
  std::FILE* jsonl_ = nullptr;
  std::string jsonl_path_;
  std::unordered_map<StreamId, StreamNames> streams_;
};

}  // namespace pr
