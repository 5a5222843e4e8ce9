// The CSV reader (CsvReader, each row's fields read as numbers) and the chunker the parallel
// readers use, over one file.
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace pr;
  static const std::string path = fuzz::scratch_dir() + "/in.csv";
  fuzz::write_bytes(path, fuzz::as_text(data, size));
  fuzz::expect_only_clear_errors("csv", [&] {
    CsvReader r(path);
    const int columns = static_cast<int>(r.header().size());
    for (std::size_t row = 0;; ++row) {
      bool more = false;
      try {
        more = r.next();
      } catch (const DataError&) {
        continue;  // a bad row: the reader promises to stay usable (a loop here is a hang)
      }
      if (!more) break;
      // One conversion per row (real, integer, unsigned, real-or-default in turn), over the row's
      // fields from a column that moves with the row, up to its first refusal, as a reader
      // refuses a row at its first bad field. (Every conversion of every field made ~50 throws
      // per input, and under ASan each throw is two system calls: most of the time.)
      const int first = columns > 0 ? static_cast<int>((row / 4) % static_cast<std::size_t>(columns)) : 0;
      try {
        for (int k = 0; k < columns; ++k) {
          const int c = (first + k) % columns;
          switch (row % 4) {
            case 0: (void)r.real(c); break;
            case 1: (void)r.integer(c); break;
            case 2: (void)r.uinteger(c); break;
            default: (void)r.real_or(c, 0.0); break;
          }
        }
      } catch (const DataError&) {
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
