// The BVH reader (bvh_reader: header, joint mapping, motion lines, forward kinematics) over one file.
#include "fuzz/fuzz_util.hpp"
#include "nodes/bvh_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace pr;
  static const std::string path = fuzz::scratch_dir() + "/in.bvh";
  fuzz::write_bytes(path, fuzz::as_text(data, size));
  fuzz::expect_only_clear_errors("bvh", [&] {
    Params p;
    p.set("path", path);
    auto recordings = open_bvh(p);
    fuzz::drain(recordings);
  });
  return 0;
}
