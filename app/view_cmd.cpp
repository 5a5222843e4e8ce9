// primereach view — a self-contained HTML viewer page of a curated dataset, its ground truth and
// any predictions (viewer/view_page.hpp). Exit 0; 65 when a --pred folder was left out entirely,
// --eval could not be used, or a ground-truth file could not be read (the page is still written);
// 65 without a page when the dataset gives no sequence; 64 on usage errors.
#include <filesystem>

#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "viewer/view_page.hpp"

namespace pr::cli {
namespace {

struct ViewArgs {
  std::string dataset, out, split = "all", eval_dir;
  std::vector<std::string> preds, methods;
};

int view(const ViewArgs& a) {
  viewer::ViewOptions o;
  o.dataset = a.dataset;
  o.out = a.out;
  o.split = a.split;
  o.eval_dir = a.eval_dir;
  if (!a.methods.empty() && a.methods.size() != a.preds.size()) {
    spdlog::error("view: give one --method per --pred ({} --pred, {} --method)", a.preds.size(), a.methods.size());
    return kUsage;
  }
  for (std::size_t i = 0; i < a.preds.size(); ++i) o.preds.push_back({a.preds[i], a.methods.empty() ? "" : a.methods[i]});
  return report_errors("view " + a.dataset, [&] {
    const viewer::ViewResult r = viewer::write_view_page(o);
    std::string names;
    for (const std::string& m : r.methods) names += (names.empty() ? "" : ", ") + m;
    spdlog::info("view: wrote {} ({:.1f} MB): {} sequences, methods: {}", a.out, r.page_bytes / 1e6, r.sequences, names);
    if (!r.dropped_methods.empty()) {
      std::string dropped;
      for (const std::string& m : r.dropped_methods) dropped += (dropped.empty() ? "" : ", ") + m;
      spdlog::error("view: the page was written without: {}", dropped);
    }
    return r.ok() ? kOk : kDataErr;
  });
}

}  // namespace

void add_view(CLI::App& app, int& rc) {
  auto a = std::make_shared<ViewArgs>();
  auto* c = app.add_subcommand("view", "self-contained HTML viewer page: sequences, 3D skeletons, gaze, timeline, metrics");
  c->add_option("dataset", a->dataset, "curated dataset folder (primereach curate --out)")->required();
  c->add_option("--pred", a->preds, "predictions folder: <id>.npy (N,22,3), canonical frame (repeatable)");
  c->add_option("--method", a->methods, "method name per --pred (default: the folder's name)");
  c->add_option("--eval", a->eval_dir, "a primereach evaluate --out folder: its metrics, thresholds and θ₀ are shown");
  c->add_option("--split", a->split, "which sequences the page lists")
      ->check(CLI::IsMember({"test", "train", "all"}))
      ->capture_default_str();
  c->add_option("--out", a->out, "the page to write (.html)")->required();
  c->callback([a, &rc] { rc = view(*a); });
}

}  // namespace pr::cli
