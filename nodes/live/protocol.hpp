#pragma once
// The live input protocol, version 1 (../shared/spec/live-protocol.md): one ZeroMQ frame = one
// msgpack map with string keys. This is the external wire contract; it is independent of the
// graph's internal envelope codec (messages/codec.hpp), so it never changes with it.
//
// decode() turns one message into a typed Message (sample batches as the graph's own payloads,
// so the live_source node passes them on as they are) or throws Malformed with a counter kind.
// encode() is its inverse, used by clients (`primereach replay`) and tests.
//
// Extensions beyond the spec (all optional keys, which v1 receivers ignore):
//   event.key (str): the client's id of the event, echoed in the live output as `key`.
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "messages/payloads.hpp"

namespace pr::live {

inline constexpr int kVersion = 1;
inline constexpr std::size_t kMaxMessageBytes = std::size_t{16} << 20;  // 16 MiB

struct Hello {
  std::string dataset = "live";
  std::string device;
  char world_up = 'z';
  bool has_device_T_cpf = false;  // false: the Aria Gen 1 CAD value (input-formats.md)
  Pose device_T_cpf;
  bool has_list = false;          // `has` was given
  std::vector<std::string> has;   // types the client will send
  bool operator==(const Hello&) const = default;
};

struct Bye {
  bool operator==(const Bye&) const = default;
};

/// One message. Sample batches reuse the graph's payloads: gaze directions come from yaw/pitch
/// (and go back to them in encode: dir.z must be > 0); hands are in the device frame with
/// in_device_frame = true and valid = conf > 0; an event's source is "live".
using Body = std::variant<Hello, PoseBatch, GazeSampleBatch, HandBatch, ObjectInfo, ObjectStateBatch, BodyBatch,
                          Event, Bye>;

struct Message {
  std::string stream;
  std::uint64_t seq = 0;
  Body body;
};

/// The `type` string of a body ("hello", "pose", ...).
const char* type_name(const Body& b);

/// A message the receiver cannot use. `kind` is the counter it is counted under:
///   not_msgpack, not_a_map, missing_key, wrong_type, unequal_columns, not_finite, unknown_type,
///   bad_version, bad_stream, bad_value
/// (the receiver adds multi_frame and oversized, which it sees before decoding). `stream` and
/// `seq` are filled when the message got that far (else empty and -1).
class Malformed : public std::runtime_error {
 public:
  Malformed(std::string kind, std::string message, std::string stream = {}, long long seq = -1)
      : std::runtime_error(std::move(message)), kind(std::move(kind)), stream(std::move(stream)), seq(seq) {}
  std::string kind;
  std::string stream;
  long long seq;
};

/// The malformed kinds above, in counter order.
const std::vector<std::string>& malformed_kinds();

/// True when `id` is 1–128 characters of [A-Za-z0-9._-].
bool valid_stream_id(std::string_view id);

Message decode(std::string_view bytes);
std::string encode(const Message& m);

}  // namespace pr::live
