// The graph file / graph line parser, then the structure and port-type checks and the drawing.
#include "fuzz/fuzz_util.hpp"
#include "graphs/graph_check.hpp"
#include "graphs/graph_dot.hpp"
#include "graphs/graph_spec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace pr;
  const std::string text(fuzz::as_text(data, size));
  fuzz::expect_only_clear_errors("graph text", [&] {
    const GraphSpec spec = parse_graph_text(text, "input.graph");
    (void)to_dot(spec);
    check_graph(spec);
  });
  fuzz::expect_only_clear_errors("graph line", [&] { check_graph(parse_graph_line(text.substr(0, text.find('\n')))); });
  return 0;
}
