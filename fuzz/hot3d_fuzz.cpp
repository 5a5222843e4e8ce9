// hot3d_reader on a small recording (fuzz/templates/hot3d) with one of its files replaced by the input.
#include "fuzz/fuzz_util.hpp"
#include "nodes/hot3d_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static pr::fuzz::FolderCase folder("hot3d");
  folder.run(data, size, [](const pr::Params& p) { return pr::open_hot3d(p); });
  return 0;
}
