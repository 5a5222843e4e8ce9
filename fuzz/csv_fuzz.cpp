// The CSV reader (CsvReader, every field read as a number) and the chunker the parallel
// readers use, over one file.
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace pr;
  static const std::string path = fuzz::scratch_dir() + "/in.csv";
  fuzz::write_bytes(path, fuzz::as_text(data, size));
  fuzz::expect_only_clear_errors("csv", [&] {
    CsvReader r(path);
    const int columns = static_cast<int>(r.header().size());
    for (;;) {
      bool more = false;
      try {
        more = r.next();
      } catch (const DataError&) {
        continue;  // a bad row: the reader promises to stay usable (a loop here is a hang)
      }
      if (!more) break;
      for (int c = 0; c < columns; ++c) {
        try {
          (void)r.real(c);
        } catch (const DataError&) {
        }
        try {
          (void)r.integer(c);
        } catch (const DataError&) {
        }
      }
    }
  });
  fuzz::expect_only_clear_errors("csv chunker", [&] {
    CsvChunker chunker(path, 4096);
    std::string text;
    bool at_end = false;
    while (chunker.next(text, at_end)) {
    }
  });
  return 0;
}
