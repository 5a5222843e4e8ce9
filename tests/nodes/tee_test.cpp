// tee: forwards every envelope unchanged and takes no parameters.
#include <gtest/gtest.h>

#include "nodes/tee.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace tee_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

TEST(Tee, ForwardsEveryEnvelopeUnchanged) {
  std::vector<Envelope> in;
  StreamInfo info;
  info.recording = "r";
  in.push_back(test::env(info, 3, 0));
  EventBatch ev;
  ev.events.push_back(Event{});
  in.push_back(test::env(ev, 3, 5));
  in.push_back(test::env(EndOfStream{"r", false, {}}, 3, 9));
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<Tee>(Params{}));
  const auto out = test::run_nodes(in, std::move(nodes));
  ASSERT_EQ(out.size(), in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    EXPECT_EQ(out[i].type(), in[i].type());
    EXPECT_EQ(out[i].header.stream, 3u);
    EXPECT_EQ(out[i].header.t_capture, in[i].header.t_capture);
  }
  EXPECT_EQ(out[1].get<EventBatch>()->events.size(), 1u);
}

TEST(Tee, TakesNoParameters) {
  Params p;
  p.set("branches", "2");
  EXPECT_THROW(Tee{p}, ConfigError);
}

}  // namespace tee_test
}  // namespace pr
