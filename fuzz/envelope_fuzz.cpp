// The msgpack envelope codec of ZeroMQ links: input = [2-byte header length][header][payload].
// Whatever decodes must encode again and decode to the same header.
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace pr;
  if (size < 2) return 0;
  const std::size_t header_bytes = std::min<std::size_t>(data[0] | (data[1] << 8), size - 2);
  const std::string_view header = fuzz::as_text(data + 2, header_bytes);
  const std::string_view payload = fuzz::as_text(data + 2 + header_bytes, size - 2 - header_bytes);
  fuzz::expect_only_clear_errors("envelope", [&] {
    std::uint64_t link = 0;
    const Header h = decode_header(header, link);
    if (is_link_control(h.type)) {
      (void)decode_link_control(payload);
      return;
    }
    const Envelope env = decode(header, payload);
    const EncodedEnvelope again = encode(env);
    const Envelope back = decode(again.header, again.payload);
    if (!(back.header == env.header)) std::abort();
  });
  return 0;
}
