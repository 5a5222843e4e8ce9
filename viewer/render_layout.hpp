#pragma once
// The layout of one render panel (internal to viewer/render_*.cpp): sizes scale with the panel,
// the title band on top and the frame counter and timeline at the bottom are kept clear of the
// drawing, so the camera fit (render_scene.cpp) and the drawing (render_draw.cpp) agree on it.
#include <algorithm>

namespace pr::viewer {

struct Layout {
  double scale;  // 1 at 480 px
  double safe_left, safe_right, safe_top, safe_bottom;  // where the fitted points may land
  double joint_radius, bone_width, title_size, text_size, margin;

  Layout(int width, int height)
      : scale(std::clamp(std::min(width, height) / 480.0, 0.4, 4.0)),
        safe_left(14 * scale),
        safe_right(width - 14 * scale),
        safe_top(36 * scale),
        safe_bottom(height - 44 * scale),
        joint_radius(4 * scale),
        bone_width(2.6 * scale),
        title_size(15 * scale),
        text_size(12 * scale),
        margin(10 * scale) {}
};

inline constexpr int kMinPanelSize = 96, kMaxPanelSize = 4096;

}  // namespace pr::viewer
