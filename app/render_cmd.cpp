// primereach render DATASET --id ID [--pred DIR [--method NAME]]... --out FILE.mp4|.gif|.png
// Stick-figure stills and videos of one sequence (viewer/render.hpp): ground truth, then each
// prediction, side by side from one fixed camera, with a sidecar FILE.json giving the camera.
// Exit codes: 64 bad options (e.g. the --out extension, --frame out of range); 65 an unknown id or
// unusable ground truth, or any --pred panel left out (missing folder, missing or malformed
// <id>.npy: named, and the render still written without it); 70 encoding or writing failed.
#include <memory>

#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "nodes/io/csv.hpp"
#include "viewer/render.hpp"

namespace pr::cli {
namespace {

struct RenderArgs {
  std::string dataset, id;
  std::vector<std::string> preds, methods;
  std::vector<viewer::PredictionSource> sources;  // --pred with the --method that follows it
  viewer::RenderOptions options;
};

int render(const RenderArgs& a) {
  if (!viewer::output_format(a.options.out)) {
    spdlog::error("render: --out {}: give a .png, .mp4 or .gif file", a.options.out);
    return kUsage;
  }
  viewer::LoadedScene loaded;
  try {
    loaded = viewer::load_scene(a.dataset, a.id, a.sources);
  } catch (const DataError& e) {
    spdlog::error("render: {}", e.what());
    return kDataErr;
  } catch (const std::exception& e) {
    spdlog::error("render {}: {}", a.dataset, e.what());
    return kDataErr;
  }
  try {
    viewer::render_to_file(loaded.scene, a.options);
  } catch (const std::invalid_argument& e) {
    spdlog::error("render: {}", e.what());
    return kUsage;
  } catch (const std::exception& e) {
    spdlog::error("render: {}", e.what());
    return kSoftware;
  }
  if (!loaded.dropped.empty()) {
    spdlog::error("render: {} of {} --pred panels left out (written without them):", loaded.dropped.size(),
                  a.sources.size());
    for (const std::string& d : loaded.dropped) spdlog::error("render:   {}", d);
    return kDataErr;
  }
  return kOk;
}

}  // namespace

void add_render(CLI::App& app, int& rc) {
  auto a = std::make_shared<RenderArgs>();
  auto* c = app.add_subcommand("render", "stick-figure still (.png) or video (.mp4, .gif) of one sequence, methods side by side");
  c->add_option("dataset", a->dataset, "curated dataset folder (primereach curate --out)")->required();
  c->add_option("--id", a->id, "the sequence's id (index.json)")->required();
  auto* pred = c->add_option("--pred", a->preds, "predictions folder: <id>.npy (N,22,3), canonical frame (repeatable)")
                   ->allow_extra_args(false);
  auto* method = c->add_option("--method", a->methods, "name of the --pred before it (default: the folder's name)")
                     ->allow_extra_args(false);
  c->add_option("--out", a->options.out, "FILE.png (frame --frame), FILE.mp4 or FILE.gif; also FILE.json (the camera)")->required();
  c->add_option("--frame", a->options.frame, "the still's frame (png)")->capture_default_str();
  c->add_option("--width", a->options.width, "panel width in pixels")->capture_default_str();
  c->add_option("--height", a->options.height, "panel height in pixels")->capture_default_str();
  c->add_option("--fps", a->options.fps, "video frame rate (one frame per motion frame)")->capture_default_str();
  c->callback([a, c, pred, method, &rc] {
    // Pair each --method with the --pred just before it, in command-line order.
    a->sources.clear();
    std::size_t next_pred = 0, next_method = 0;
    for (const CLI::Option* o : c->parse_order()) {
      if (o == pred) {
        a->sources.push_back({a->preds.at(next_pred++), ""});
      } else if (o == method) {
        const std::string& name = a->methods.at(next_method++);
        if (a->sources.empty() || !a->sources.back().method.empty()) {
          spdlog::error("render: --method {}: give it right after its --pred", name);
          rc = kUsage;
          return;
        }
        a->sources.back().method = name;
      }
    }
    rc = render(*a);
  });
}

}  // namespace pr::cli
