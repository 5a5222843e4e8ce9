// Drawing one frame of a render with cairo (viewer/render.hpp): per panel, in this order, the
// light background, the floor grid on y = 0, the pelvis's path on the floor so far, the target (wire box, or a ringed point), the gaze
// ray from the head (joint 15) where the frame has gaze, the bones (left side a light shade of
// the method's colour, right side a dark one, the spine between), the joints as discs in the
// method's colour (far ones first), then the title, the prime/reach badges, the frame counter
// and a timeline with the prime frame and the reach moment. The method's exact colour is used
// for the joint discs only, so a pixel of that colour means a joint is there.
#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>
#include <stdexcept>

#include <cairo.h>
#include <fmt/format.h>

#include "nodes/motion/motion.hpp"
#include "viewer/render.hpp"
#include "viewer/render_layout.hpp"

namespace pr::viewer {
namespace {

struct Color {
  double r, g, b;
};
Color to_color(Rgb c) { return {c.r / 255.0, c.g / 255.0, c.b / 255.0}; }
Color mix(Color a, Color b, double t) { return {a.r + (b.r - a.r) * t, a.g + (b.g - a.g) * t, a.b + (b.b - a.b) * t}; }
// Every colour goes through 8 bits, so the drawn pixels equal the colours the sidecar names.
Color quantised(Color c) {
  auto q = [](double v) { return std::round(std::clamp(v, 0.0, 1.0) * 255) / 255; };
  return {q(c.r), q(c.g), q(c.b)};
}

const Color kBackground{247 / 255.0, 247 / 255.0, 244 / 255.0};
const Color kGrid{212 / 255.0, 212 / 255.0, 206 / 255.0};
const Color kText{68 / 255.0, 68 / 255.0, 68 / 255.0};
const Color kGaze{214 / 255.0, 47 / 255.0, 140 / 255.0};
const Color kTarget{118 / 255.0, 98 / 255.0, 74 / 255.0};
const Color kWhite{1, 1, 1}, kBlack{0, 0, 0};
constexpr double kNear = 0.05;  // metres: segments are clipped at this depth

enum class Side { left, right, centre };
Side side_of(int joint) {
  const std::string name = motion::kJointNames[static_cast<std::size_t>(joint)];
  if (name.rfind("left_", 0) == 0) return Side::left;
  if (name.rfind("right_", 0) == 0) return Side::right;
  return Side::centre;
}

struct Shades {
  Color joint, left, right, centre, dark;
};
Shades shades(Rgb c) {
  const Color base = to_color(c);
  return {quantised(base), quantised(mix(base, kWhite, 0.45)), quantised(mix(base, kBlack, 0.38)),
          quantised(mix(mix(base, kBlack, 0.2), Color{0.5, 0.5, 0.5}, 0.35)), quantised(mix(base, kBlack, 0.3))};
}

void set(cairo_t* cr, Color c) { cairo_set_source_rgb(cr, c.r, c.g, c.b); }

}  // namespace

struct FrameRenderer::Impl {
  const RenderScene& scene;
  Camera cam;
  int fps;
  Layout layout;
  cairo_surface_t* surface = nullptr;
  cairo_t* cr = nullptr;
  std::vector<Shades> colors;
  double grid_x0 = 0, grid_x1 = 0, grid_z0 = 0, grid_z1 = 0;
  double ox = 0;  // the current panel's x offset

  Impl(const RenderScene& s, const Camera& c, int f) : scene(s), cam(c), fps(f), layout(c.width, c.height) {
    const int width = c.width * static_cast<int>(s.panels.size());
    surface = cairo_image_surface_create(CAIRO_FORMAT_ARGB32, width, c.height);
    if (cairo_surface_status(surface) != CAIRO_STATUS_SUCCESS) {
      const std::string why = cairo_status_to_string(cairo_surface_status(surface));
      cairo_surface_destroy(surface);
      throw std::runtime_error(fmt::format("cairo: cannot make a {}x{} image: {}", width, c.height, why));
    }
    cr = cairo_create(surface);
    for (const RenderPanel& p : s.panels) colors.push_back(shades(p.color));
    // The floor grid covers the ground under everything drawn, with half a metre to spare.
    double x0 = s.target.x(), x1 = x0, z0 = s.target.z(), z1 = z0;
    for (const RenderPanel& p : s.panels)
      for (const BodyPose& pose : p.joints)
        for (const Vec3& j : pose) {
          x0 = std::min(x0, j.x()), x1 = std::max(x1, j.x());
          z0 = std::min(z0, j.z()), z1 = std::max(z1, j.z());
        }
    constexpr double kStep = 0.5;
    grid_x0 = std::floor(x0 / kStep - 1) * kStep, grid_x1 = std::ceil(x1 / kStep + 1) * kStep;
    grid_z0 = std::floor(z0 / kStep - 1) * kStep, grid_z1 = std::ceil(z1 / kStep + 1) * kStep;
  }
  ~Impl() {
    cairo_destroy(cr);
    cairo_surface_destroy(surface);
  }

  Eigen::Vector2d pixel(const Eigen::Vector3d& camera_point) const {
    const Eigen::Vector3d p = cam.K * camera_point;
    return {p.x() / p.z() + ox, p.y() / p.z()};
  }

  // A world segment, clipped at the near plane; returns false when wholly behind it.
  bool segment(const Vec3& a, const Vec3& b) {
    Eigen::Vector3d ca = cam.to_camera(a), cb = cam.to_camera(b);
    if (ca.z() < kNear && cb.z() < kNear) return false;
    if (ca.z() < kNear) ca = ca + (cb - ca) * ((kNear - ca.z()) / (cb.z() - ca.z()));
    if (cb.z() < kNear) cb = cb + (ca - cb) * ((kNear - cb.z()) / (ca.z() - cb.z()));
    const Eigen::Vector2d pa = pixel(ca), pb = pixel(cb);
    cairo_move_to(cr, pa.x(), pa.y());
    cairo_line_to(cr, pb.x(), pb.y());
    return true;
  }

  void line(const Vec3& a, const Vec3& b, Color c, double width) {
    if (!segment(a, b)) return;
    set(cr, c);
    cairo_set_line_width(cr, width);
    cairo_stroke(cr);
  }

  void text(const std::string& s, double x, double y, double size, Color c, bool bold) {
    cairo_select_font_face(cr, "DejaVu Sans", CAIRO_FONT_SLANT_NORMAL, bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
    cairo_set_font_size(cr, size);
    set(cr, c);
    cairo_move_to(cr, x, y);
    cairo_show_text(cr, s.c_str());
  }

  // A label on a filled rounded box, right-aligned at `right`; returns the box's left edge.
  double badge(const std::string& s, double right, double baseline, Color fill) {
    const double size = layout.text_size, pad = 4 * layout.scale;
    cairo_select_font_face(cr, "DejaVu Sans", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_BOLD);
    cairo_set_font_size(cr, size);
    cairo_text_extents_t ext;
    cairo_text_extents(cr, s.c_str(), &ext);
    const double w = ext.x_advance + 2 * pad, h = size + 2 * pad, x = right - w, y = baseline - size - pad;
    const double r = 3 * layout.scale;
    cairo_new_sub_path(cr);
    cairo_arc(cr, x + w - r, y + r, r, -M_PI / 2, 0);
    cairo_arc(cr, x + w - r, y + h - r, r, 0, M_PI / 2);
    cairo_arc(cr, x + r, y + h - r, r, M_PI / 2, M_PI);
    cairo_arc(cr, x + r, y + r, r, M_PI, 3 * M_PI / 2);
    cairo_close_path(cr);
    set(cr, fill);
    cairo_fill(cr);
    text(s, x + pad, baseline, size, kWhite, true);
    return x;
  }

  void floor_grid() {
    const double s = 0.5, w = std::max(1.0, layout.scale);
    int lines = 0;
    for (double x = grid_x0; x <= grid_x1 + 1e-9 && lines < 400; x += s, ++lines)
      line(Vec3(x, 0, grid_z0), Vec3(x, 0, grid_z1), kGrid, w);
    for (double z = grid_z0; z <= grid_z1 + 1e-9 && lines < 800; z += s, ++lines)
      line(Vec3(grid_x0, 0, z), Vec3(grid_x1, 0, z), kGrid, w);
  }

  void target(bool reached, const Shades& sh) {
    const Color c = reached ? sh.dark : kTarget;
    const double w = (reached ? 2.4 : 1.6) * layout.scale;
    if (scene.target_has_box) {
      const Vec3& lo = scene.target_min;
      const Vec3& hi = scene.target_max;
      auto corner = [&](int i) {
        return Vec3(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(), i & 4 ? hi.z() : lo.z());
      };
      for (int a = 0; a < 8; ++a)
        for (int bit : {1, 2, 4})
          if (!(a & bit)) line(corner(a), corner(a | bit), c, w);
      return;
    }
    // A point: a ring and a cross at it, and a thin drop line to the floor.
    const Vec3& o = scene.target;
    line(o, Vec3(o.x(), 0, o.z()), mix(kTarget, kBackground, 0.5), std::max(1.0, layout.scale));
    const Eigen::Vector3d co = cam.to_camera(o);
    if (co.z() < kNear) return;
    const Eigen::Vector2d p = pixel(co);
    const double r = 7 * layout.scale;
    set(cr, c);
    cairo_set_line_width(cr, w);
    cairo_new_sub_path(cr);
    cairo_arc(cr, p.x(), p.y(), r, 0, 2 * M_PI);
    cairo_move_to(cr, p.x() - 1.6 * r, p.y());
    cairo_line_to(cr, p.x() + 1.6 * r, p.y());
    cairo_move_to(cr, p.x(), p.y() - 1.6 * r);
    cairo_line_to(cr, p.x(), p.y() + 1.6 * r);
    cairo_stroke(cr);
  }

  void skeleton(const BodyPose& pose, const Shades& sh) {
    cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
    for (int j = 1; j < kBodyJoints; ++j) {
      const int parent = motion::kParents[static_cast<std::size_t>(j)];
      const Side side = side_of(j);
      line(pose[parent], pose[j], side == Side::left ? sh.left : side == Side::right ? sh.right : sh.centre,
           layout.bone_width);
    }
    cairo_set_line_cap(cr, CAIRO_LINE_CAP_BUTT);
    std::array<int, kBodyJoints> order;
    std::array<double, kBodyJoints> depth;
    for (int j = 0; j < kBodyJoints; ++j) depth[j] = cam.to_camera(pose[j]).z();
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) { return depth[a] > depth[b]; });
    set(cr, sh.joint);
    for (int j : order) {
      if (depth[j] < kNear) continue;
      const Eigen::Vector2d p = pixel(cam.to_camera(pose[j]));
      cairo_new_sub_path(cr);
      cairo_arc(cr, p.x(), p.y(), layout.joint_radius, 0, 2 * M_PI);
    }
    cairo_fill(cr);
  }

  void panel(std::size_t i, int frame) {
    const RenderPanel& p = scene.panels[i];
    const Shades& sh = colors[i];
    const double W = cam.width, H = cam.height;
    ox = static_cast<double>(i) * W;
    cairo_save(cr);
    cairo_rectangle(cr, ox, 0, W, H);
    cairo_clip(cr);
    set(cr, kBackground);
    cairo_paint(cr);
    floor_grid();

    const int n = static_cast<int>(p.joints.size());
    const int f = std::min(frame, n - 1);  // a shorter motion holds its last frame
    target(p.reach_frame >= 0 && f >= p.reach_frame, sh);
    // The pelvis's path on the floor so far, as MDM draws its trajectory.
    if (f > 0) {
      cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
      bool open = false;
      for (int k = 0; k < f; ++k) {
        const Vec3& a = p.joints[static_cast<std::size_t>(k)][0];
        const Vec3& b = p.joints[static_cast<std::size_t>(k + 1)][0];
        open = segment(Vec3(a.x(), 0, a.z()), Vec3(b.x(), 0, b.z())) || open;
      }
      if (open) {
        set(cr, sh.left);
        cairo_set_line_width(cr, 1.6 * layout.scale);
        cairo_stroke(cr);
      }
    }
    const BodyPose& pose = p.joints[static_cast<std::size_t>(f)];
    if (f < static_cast<int>(p.gaze.size()) && p.gaze[static_cast<std::size_t>(f)]) {
      // As long as the head's distance to the target, and a bit: the ray ends near what it looks at.
      const Vec3& head = pose[15];
      const double len = std::clamp((scene.target - head).norm() + 0.25, 0.3, 3.0);
      cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
      line(head, head + *p.gaze[static_cast<std::size_t>(f)] * len, kGaze, 2 * layout.scale);
      cairo_set_line_cap(cr, CAIRO_LINE_CAP_BUTT);
    }
    skeleton(pose, sh);

    // Title, marks, counter, timeline.
    const double m = layout.margin;
    text(p.method, ox + m, m + layout.title_size, layout.title_size, sh.dark, true);
    double right = ox + W - m;
    const int hold = std::max(1, fps / 2);  // a mark stays half a second, so a video shows it
    const double baseline = m + layout.title_size;
    if (p.reach_frame >= 0 && frame >= p.reach_frame && frame < p.reach_frame + hold)
      right = badge(fmt::format("reach @{}", p.reach_frame), right, baseline, sh.dark) - 4 * layout.scale;
    if (scene.prime_frame >= 0 && frame >= scene.prime_frame && frame < scene.prime_frame + hold)
      badge(fmt::format("prime @{}", scene.prime_frame), right, baseline, kGaze);

    const int total = scene.frames();
    std::string counter = fmt::format("frame {} / {}", frame, total - 1);
    if (frame >= n) counter += fmt::format("  (ended at {})", n - 1);
    text(counter, ox + m, H - m - 12 * layout.scale, layout.text_size, kText, false);
    const double y = H - m, x0 = ox + m, x1 = ox + W - m;
    auto at = [&](int k) { return x0 + (x1 - x0) * k / std::max(1, total - 1); };
    cairo_set_line_width(cr, 3 * layout.scale);
    set(cr, mix(kGrid, kBackground, 0.2));
    cairo_move_to(cr, x0, y);
    cairo_line_to(cr, x1, y);
    cairo_stroke(cr);
    set(cr, mix(kText, kBackground, 0.45));
    cairo_move_to(cr, x0, y);
    cairo_line_to(cr, at(frame), y);
    cairo_stroke(cr);
    cairo_set_line_width(cr, 2 * layout.scale);
    auto tick = [&](int k, Color c) {
      set(cr, c);
      cairo_move_to(cr, at(k), y - 6 * layout.scale);
      cairo_line_to(cr, at(k), y + 6 * layout.scale);
      cairo_stroke(cr);
    };
    if (scene.prime_frame >= 0 && scene.prime_frame < total) tick(scene.prime_frame, kGaze);
    if (p.reach_frame >= 0) tick(p.reach_frame, sh.dark);
    set(cr, kText);
    cairo_new_sub_path(cr);
    cairo_arc(cr, at(frame), y, 3.5 * layout.scale, 0, 2 * M_PI);
    cairo_fill(cr);
    cairo_restore(cr);
    if (i > 0) {  // a divider between panels
      set(cr, kGrid);
      cairo_set_line_width(cr, 1);
      cairo_move_to(cr, ox + 0.5, 0);
      cairo_line_to(cr, ox + 0.5, H);
      cairo_stroke(cr);
    }
  }
};

FrameRenderer::FrameRenderer(const RenderScene& scene, const Camera& camera, int fps)
    : impl_(std::make_unique<Impl>(scene, camera, fps)) {}
FrameRenderer::~FrameRenderer() = default;

void FrameRenderer::draw(int frame) {
  for (std::size_t i = 0; i < impl_->scene.panels.size(); ++i) impl_->panel(i, frame);
  cairo_surface_flush(impl_->surface);
}
const std::uint8_t* FrameRenderer::data() const { return cairo_image_surface_get_data(impl_->surface); }
int FrameRenderer::stride() const { return cairo_image_surface_get_stride(impl_->surface); }
int FrameRenderer::width() const { return cairo_image_surface_get_width(impl_->surface); }
int FrameRenderer::height() const { return cairo_image_surface_get_height(impl_->surface); }

Rgb FrameRenderer::background() { return {247, 247, 244}; }  // kBackground

std::vector<Rgb> FrameRenderer::solid_colors() const {
  auto rgb = [](Color c) {
    auto b = [](double v) { return static_cast<std::uint8_t>(std::lround(std::clamp(v, 0.0, 1.0) * 255)); };
    return Rgb{b(c.r), b(c.g), b(c.b)};
  };
  std::vector<Rgb> out;
  for (Color c : {kBackground, kGrid, kText, kGaze, kTarget, kWhite, mix(kTarget, kBackground, 0.5),
                  mix(kGrid, kBackground, 0.2), mix(kText, kBackground, 0.45)})
    out.push_back(rgb(c));
  for (const Shades& s : impl_->colors)
    for (Color c : {s.joint, s.left, s.right, s.centre, s.dark}) out.push_back(rgb(c));
  return out;
}

void FrameRenderer::write_png(const std::string& path) const {
  const cairo_status_t st = cairo_surface_write_to_png(impl_->surface, path.c_str());
  if (st != CAIRO_STATUS_SUCCESS) throw std::runtime_error(fmt::format("{}: cannot write PNG: {}", path, cairo_status_to_string(st)));
}

}  // namespace pr::viewer
