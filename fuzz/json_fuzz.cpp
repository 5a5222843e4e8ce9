// The streaming JSON reader: JsonArrayStream over a file (the array under "frames", as ADT's
// Skeleton_*.json), each element walked by JsonCursor; and JsonCursor over the whole input.
#include "fuzz/fuzz_util.hpp"
#include "nodes/io/json_stream.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace pr;
  static const std::string path = fuzz::scratch_dir() + "/in.json";
  fuzz::write_bytes(path, fuzz::as_text(data, size));
  fuzz::expect_only_clear_errors("json stream", [&] {
    JsonArrayStream stream(path, "frames");
    std::string element;
    std::size_t line = 0, n = 0;
    while (stream.next(element, line)) {
      if (++n > 1'000'000) std::abort();  // more elements than bytes: a runaway loop
      fuzz::expect_only_clear_errors("json element", [&] {
        JsonCursor c(element, path);
        c.skip();
      });
    }
  });
  fuzz::expect_only_clear_errors("json cursor", [&] {
    JsonCursor c(fuzz::as_text(data, size), "input");
    c.skip();
    (void)c.at_end();
  });
  return 0;
}
