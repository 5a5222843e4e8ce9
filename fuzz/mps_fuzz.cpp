// mps_reader on a small recording (fuzz/templates/mps) with one of its files replaced by the input.
#include "fuzz/fuzz_util.hpp"
#include "nodes/mps_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static pr::fuzz::FolderCase folder("mps");
  folder.run(data, size, [](const pr::Params& p) { return pr::open_mps(p); });
  return 0;
}
