// The live protocol decoder (../shared/spec/live-protocol.md): one message as the receiver gets it.
// Whatever decodes must encode again and decode.
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace pr;
  fuzz::expect_only_clear_errors("live", [&] {
    const live::Message m = live::decode(fuzz::as_text(data, size));
    (void)live::decode(live::encode(m));
  });
  return 0;
}
