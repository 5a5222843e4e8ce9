// The .npy decoder (features, joints, Mean/Std): header dictionary, dtype, shape and data size.
#include "fuzz/fuzz_util.hpp"
#include "nodes/io/npy.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace pr;
  fuzz::expect_only_clear_errors("npy", [&] { (void)decode_npy(std::string(fuzz::as_text(data, size)), "input.npy"); });
  return 0;
}
