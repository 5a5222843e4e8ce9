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

}  // namespace pr
