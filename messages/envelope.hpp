#pragma once
// The unit that travels between nodes: a fixed header plus an immutable, shared payload.
// Inside a process nothing is serialised; at a process boundary codec.hpp encodes it.
#include <memory>
#include <utility>

#include "messages/payloads.hpp"

namespace pr {

using StreamId = std::uint64_t;

enum HeaderFlags : std::uint32_t {
  kFlagNone = 0,
  kFlagReplay = 1u << 0,  // read from a recording (not live)
};

/// Encoded as a positional msgpack array: fields are only ever appended, never reordered.
struct Header {
  std::uint16_t type = 0;
  std::uint16_t version = 1;      // payload schema version for this type
  StreamId stream = 0;            // one recording / live session
  std::uint64_t seq = 0;          // per-stream, per-hop sequence number
  TimeNs t_capture = 0;           // first sample time (device clock)
  TimeNs t_emit = 0;              // wall-clock ns when the (decisive) input entered the graph; 0 offline
  std::uint32_t flags = kFlagNone;
  bool operator==(const Header&) const = default;
};

/// Released when the last copy of the envelope that carries it is destroyed. Sources use it to
/// bound how many of their messages are alive in the graph (back-pressure).
class FlowToken {
 public:
  virtual ~FlowToken() = default;
};

struct Envelope {
  Header header;
  std::shared_ptr<const Payload> payload;
  std::shared_ptr<FlowToken> token;  // optional

  MsgType type() const { return static_cast<MsgType>(header.type); }
  template <class T>
  const T* get() const { return payload ? std::get_if<T>(payload.get()) : nullptr; }
};

/// Builds an envelope; the header type follows the payload.
template <class T>
Envelope make_envelope(StreamId stream, std::uint64_t seq, TimeNs t_capture, T&& body) {
  Envelope e;
  e.payload = std::make_shared<const Payload>(std::forward<T>(body));
  e.header.type = static_cast<std::uint16_t>(type_of(*e.payload));
  e.header.stream = stream;
  e.header.seq = seq;
  e.header.t_capture = t_capture;
  return e;
}

}  // namespace pr
