#pragma once
// msgpack codec for envelopes crossing a process boundary: two frames, [header][payload].
// The header is a positional array (append-only); payloads are maps keyed by field name, with
// sample columns as little-endian binary blobs, so fields can be added without breaking old
// readers. Decoding never trusts sizes: every count is checked against the bytes present.
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "messages/envelope.hpp"

namespace pr {

/// Highest payload schema version this build writes and reads.
inline constexpr std::uint16_t kSchemaVersion = 1;
/// Default bound on one encoded message (header + payload).
inline constexpr std::size_t kDefaultMaxMessageBytes = 64u << 20;

class DecodeError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct EncodedEnvelope {
  std::string header;
  std::string payload;
};

EncodedEnvelope encode(const Envelope& env);
std::string encode_header(const Header& h);
std::string encode_payload(const Payload& p);

/// Throws DecodeError with a message naming what is wrong (never crashes on hostile bytes).
Header decode_header(std::string_view bytes);
Envelope decode(std::string_view header, std::string_view payload,
                std::size_t max_bytes = kDefaultMaxMessageBytes);

// ---- zmq links (nodes/zmq_sink.hpp -> nodes/zmq_source.hpp) ------------------------------------
// A link message is the same two frames [header][payload]. A zmq_sink appends header field 7,
// `link`: a random non-zero id of the sending zmq_sink, to every message it sends; absent or 0
// means an anonymous sender (a raw socket). Readers that know only fields 0..6 ignore it.
// Besides envelopes, a link carries control messages: header type kLinkHello or kLinkHeartbeat
// (stream 0, seq 0; not a MsgType, so decode() refuses them and they never enter a graph), payload
// a msgpack map:
//   hello      {"name": str, "host": str, "pid": int, "heartbeat_s": float}  first message of a link
//   heartbeat  {"sent": int}   envelopes sent so far; while the link is otherwise silent
// The end of a link is an envelope: EndOfStream{end_of_link = true} on stream 0, with counters
// {"sent": envelopes sent before it}.
inline constexpr std::uint16_t kLinkHello = 200, kLinkHeartbeat = 201;
inline bool is_link_control(std::uint16_t type) { return type == kLinkHello || type == kLinkHeartbeat; }

struct LinkControl {
  std::string name, host;    // hello
  std::int64_t pid = 0;      // hello
  double heartbeat_s = 0;    // hello: the sender's heartbeat period (0: it sends none)
  std::int64_t sent = 0;     // heartbeat
};

/// encode() with header field 7 = `link`.
EncodedEnvelope encode(const Envelope& env, std::uint64_t link);
EncodedEnvelope encode_link_control(std::uint16_t type, std::uint64_t link, const LinkControl& c);
/// decode_header() that also returns header field 7 (0 when absent) in `link`.
Header decode_header(std::string_view bytes, std::uint64_t& link);
LinkControl decode_link_control(std::string_view payload);

}  // namespace pr
