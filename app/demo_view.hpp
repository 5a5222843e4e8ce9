#pragma once
// The main job's pictures: the viewer page of a curated dataset (with the generated methods when
// the model stage ran) and stick-figure renders of a few test sequences (see demo_view.cpp).
#include <string>
#include <vector>

namespace pr::cli {

/// A method's predictions folder as the page and the renders name it.
struct ShownMethod {
  std::string dir, name;
};

struct DemoViewOptions {
  std::string dataset;             // a curated folder
  std::string page;                // the viewer page to write (.html)
  std::string renders;             // folder for the renders; empty: none
  std::string split = "all";       // the page's split
  std::vector<ShownMethod> methods;          // on the page, after the ground truth
  std::vector<ShownMethod> render_methods;   // side by side with the ground truth in the renders
  int render_count = 3;                      // the first test sequences (by id) that are rendered
};

/// Writes the page and the renders (<id>.mp4 and a still <id>.png at the prime frame, each with
/// its camera sidecar). Returns the number of problems (each logged; what could be written is).
int write_demo_views(const DemoViewOptions& options);

}  // namespace pr::cli
