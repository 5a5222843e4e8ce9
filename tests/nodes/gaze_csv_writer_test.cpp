#include "nodes/gaze_csv_writer.hpp"

#include <gtest/gtest.h>

#include <filesystem>

#include "util/test_util.hpp"

namespace pr {
namespace gaze_csv_writer_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

TEST(GazeCsvWriter, WritesTheDocumentedColumnsAndPassesEverythingOn) {
  const std::string dir = test::temp_dir("gaze_csv");
  Params p;
  p.set("file", dir + "/{recording}.csv");
  std::vector<std::unique_ptr<Node>> nodes;
  nodes.push_back(std::make_unique<GazeCsvWriter>(p));
  StreamInfo info;
  info.recording = "rec";
  GazeRayBatch rays{{{87551170907000, Vec3(0.1, 1.5, 2), Vec3(0, 0, 1), std::nan("")},
                     {87551204235000, Vec3(0.1, 1.5, 2), Vec3(0.6, -0.8, 0), 0.511755}}};
  auto out = test::run_nodes({test::env(info), test::env(rays), test::env(EndOfStream{"rec", false, {}})}, std::move(nodes));
  EXPECT_EQ(out.size(), 3u);
  EXPECT_EQ(test::read_text(dir + "/rec.csv"),
            "t_s,ox,oy,oz,dx,dy,dz,depth_m\n"
            "87551.170907000,0.1,1.5,2,0,0,1,\n"
            "87551.204235000,0.1,1.5,2,0.6,-0.8,0,0.511755\n");
  for (const auto& e : std::filesystem::directory_iterator(dir)) EXPECT_EQ(e.path().filename(), "rec.csv");
}

}  // namespace gaze_csv_writer_test
}  // namespace pr
