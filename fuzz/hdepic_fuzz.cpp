// hdepic_reader on a small recording (fuzz/templates/hdepic) with one of its files replaced by the input.
#include "fuzz/fuzz_util.hpp"
#include "nodes/hdepic_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static pr::fuzz::FolderCase folder("hdepic");
  folder.run(data, size, [](const pr::Params& p) { return pr::open_hdepic(p); });
  return 0;
}
