// The main job's pictures (demo_view.hpp): `primereach view` and `primereach render`, called
// in-process on what the demo curated and generated.
#include "app/demo_view.hpp"

#include <algorithm>
#include <filesystem>

#include <spdlog/spdlog.h>

#include "nodes/eval/dataset_io.hpp"
#include "viewer/render.hpp"
#include "viewer/view_page.hpp"

namespace fs = std::filesystem;

namespace pr::cli {

int write_demo_views(const DemoViewOptions& o) {
  int problems = 0;
  try {
    viewer::ViewOptions v;
    v.dataset = o.dataset;
    v.out = o.page;
    v.split = o.split;
    for (const ShownMethod& m : o.methods) v.preds.push_back({m.dir, m.name});
    const viewer::ViewResult r = viewer::write_view_page(v);
    spdlog::info("demo: {} ({} sequences, {} methods, {:.1f} MB)", o.page, r.sequences, r.methods.size(),
                 static_cast<double>(r.page_bytes) / 1e6);
    if (!r.ok()) ++problems;
  } catch (const std::exception& e) {
    spdlog::error("demo: viewer page {}: {}", o.page, e.what());
    ++problems;
  }
  if (o.renders.empty() || o.render_count <= 0) return problems;

  std::vector<std::string> ids;
  try {
    for (const eval::IndexEntry& e : eval::read_index(o.dataset).sequences)
      if (e.split == "test" && e.n_frames > 0) ids.push_back(e.id);
  } catch (const std::exception& e) {
    spdlog::error("demo: renders: {}", e.what());
    return problems + 1;
  }
  std::sort(ids.begin(), ids.end());
  if (ids.size() > static_cast<std::size_t>(o.render_count)) ids.resize(static_cast<std::size_t>(o.render_count));
  fs::create_directories(o.renders);
  std::vector<viewer::PredictionSource> preds;
  for (const ShownMethod& m : o.render_methods) preds.push_back({m.dir, m.name});
  for (const std::string& id : ids) {
    try {
      const viewer::LoadedScene loaded = viewer::load_scene(o.dataset, id, preds);
      if (!loaded.dropped.empty()) ++problems;  // named by load_scene
      viewer::RenderOptions ro;
      ro.out = (fs::path(o.renders) / (id + ".mp4")).string();
      viewer::render_to_file(loaded.scene, ro);
      ro.out = (fs::path(o.renders) / (id + ".png")).string();
      ro.frame = std::clamp(loaded.scene.prime_frame, 0, loaded.scene.frames() - 1);
      viewer::render_to_file(loaded.scene, ro);
    } catch (const std::exception& e) {
      spdlog::error("demo: render {}: {}", id, e.what());
      ++problems;
    }
  }
  spdlog::info("demo: {} renders (.mp4 and a .png still at the prime frame) under {}", ids.size(), o.renders);
  return problems;
}

}  // namespace pr::cli
