// primereach features | joints | bvh2joints | joints2bvh — the HumanML3D representation on files.
#include <algorithm>
#include <filesystem>
#include <fmt/format.h>
#include <iostream>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "nodes/bvh_reader.hpp"
#include "nodes/eval/dataset_io.hpp"
#include "nodes/io/csv.hpp"
#include "nodes/io/npy.hpp"
#include "nodes/motion/bvh_export.hpp"
#include "nodes/motion/motion.hpp"
#include "nodes/readers/stream_merger.hpp"

namespace fs = std::filesystem;

namespace pr::cli {
namespace {

void write_frames(const std::string& path, const motion::Frames& f) {
  std::vector<float> v;
  v.reserve(f.size() * 66);
  for (const auto& p : f)
    for (const auto& j : p)
      for (int k = 0; k < 3; ++k) v.push_back(static_cast<float>(j[k]));
  write_npy_f32(path, {f.size(), 22, 3}, v.data());
}

std::vector<double> vector_from(const std::string& path, std::size_t n) {
  auto a = read_npy(path);
  if (a.size() != n) throw DataError(path, fmt::format("expected {} values, got {}", n, a.size()));
  return a.data;
}

// One line of the body summary: what a person checks to see the mapping is plausible.
struct BodySummary {
  double height = 0, feet = 0;
  bool left_on_left = false;
};
BodySummary summarise(const motion::Frames& f) {
  // Standing frames: pelvis→neck within 20° of vertical (the most upright half if none is).
  double floor = 1e9;
  for (const auto& p : f) floor = std::min({floor, p[10].y(), p[11].y(), p[7].y(), p[8].y()});
  std::vector<std::pair<double, std::size_t>> upright;  // (cos tilt, frame)
  for (std::size_t t = 0; t < f.size(); ++t) upright.push_back({(f[t][12] - f[t][0]).normalized().y(), t});
  std::sort(upright.rbegin(), upright.rend());
  std::size_t n = 0;
  while (n < upright.size() && upright[n].first >= std::cos(20 * M_PI / 180)) ++n;
  if (n == 0) n = std::max<std::size_t>(1, upright.size() / 2);
  BodySummary s;
  for (std::size_t k = 0; k < n; ++k) {
    const BodyPose& p = f[upright[k].second];
    s.height += p[15].y() - floor;
    s.feet += std::min(p[10].y(), p[11].y()) - floor;
  }
  s.height /= static_cast<double>(n);
  s.feet /= static_cast<double>(n);
  // Facing +Z at frame 0 (after canonicalisation), the left hip, collar and shoulder are at +X
  // (wrists and feet may cross).
  const motion::Canonical c = motion::canonical_transform(f);
  const BodyPose p0 = c.frames({f[0]})[0];
  s.left_on_left = p0[1].x() > p0[2].x() && p0[13].x() > p0[14].x() && p0[16].x() > p0[17].x();
  return s;
}

}  // namespace

void add_motion_commands(CLI::App& app, int& rc) {
  {
    auto* cmd = app.add_subcommand("features", "joints (T,22,3) .npy → HumanML3D features (T−1,263) .npy");
    auto in = std::make_shared<std::string>(), out = std::make_shared<std::string>();
    auto opt = std::make_shared<motion::FeatureOptions>();
    cmd->add_option("joints", *in, "(T,22,3) float32/float64 .npy, Y-up metres, 20 fps")->required();
    cmd->add_option("out", *out, "(T−1,263) float32 .npy")->required();
    cmd->add_flag("--retarget", opt->retarget, "HumanML3D uniform skeleton first");
    cmd->add_flag("--fix-facing-bug", opt->fix_facing_bug, "the corrected IK facing (not HumanML3D's legacy one)");
    cmd->callback([in, out, opt, &rc] {
      try {
        const auto f = motion::joints_to_features(eval::read_motion(*in), *opt);
        std::vector<float> v(f.data(), f.data() + f.size());
        write_npy_f32(*out, {static_cast<std::size_t>(f.rows()), 263}, v.data());
        spdlog::info("features: {} rows written to {}", f.rows(), *out);
        rc = kOk;
      } catch (const std::exception& e) {
        spdlog::error("{}", e.what());
        rc = kDataErr;
      }
    });
  }
  {
    auto* cmd = app.add_subcommand("joints", "HumanML3D features (N,263) .npy → joints (N,22,3) .npy (g, canonical frame)");
    auto in = std::make_shared<std::string>(), out = std::make_shared<std::string>(), mean = std::make_shared<std::string>(),
         std = std::make_shared<std::string>();
    cmd->add_option("features", *in, "(N,263) .npy, de-normalised (or give --mean/--std)")->required();
    cmd->add_option("out", *out, "(N,22,3) float32 .npy")->required();
    cmd->add_option("--mean", *mean, "Mean.npy: the features are normalised; de-normalise first");
    cmd->add_option("--std", *std, "Std.npy (with --mean)");
    cmd->callback([in, out, mean, std, &rc] {
      try {
        auto a = read_npy(*in);
        if (a.shape.size() != 2 || a.shape[1] != 263)
          throw DataError(*in, fmt::format("expected features of shape (N, 263), got {} dims", a.shape.size()));
        motion::Features f = Eigen::Map<motion::Features>(a.data.data(), static_cast<Eigen::Index>(a.shape[0]), 263);
        if (!f.allFinite()) throw DataError(*in, "features are not finite");
        if (mean->empty() != std->empty()) throw ConfigError("joints: give --mean and --std together");
        if (!mean->empty()) motion::denormalise(f, vector_from(*mean, 263), vector_from(*std, 263));
        write_frames(*out, motion::features_to_joints(f));
        spdlog::info("joints: {} frames written to {}", f.rows(), *out);
        rc = kOk;
      } catch (const ConfigError& e) {
        spdlog::error("{}", e.what());
        rc = kUsage;
      } catch (const std::exception& e) {
        spdlog::error("{}", e.what());
        rc = kDataErr;
      }
    });
  }
  {
    auto* cmd = app.add_subcommand("bvh2joints", "BVH → 22 HumanML3D joints (T,22,3) .npy, Y-up metres; or --summary of files");
    auto paths = std::make_shared<std::vector<std::string>>();
    auto fps = std::make_shared<double>(20.0);
    auto scale = std::make_shared<std::string>();
    auto summary = std::make_shared<bool>(false);
    cmd->add_option("paths", *paths, "IN.bvh OUT.npy, or with --summary: BVH files and folders")->required();
    cmd->add_option("--fps", *fps, "output frame rate")->capture_default_str();
    cmd->add_option("--scale", *scale, "metres per BVH unit (detected for Bandai-Namco, CMU, primereach)");
    cmd->add_flag("--summary", *summary, "print one line per file: frames, rate, standing height, feet, left/right");
    cmd->callback([paths, fps, scale, summary, &rc] {
      rc = kOk;
      if (!*summary) {
        if (paths->size() != 2) {
          spdlog::error("bvh2joints: give IN.bvh OUT.npy");
          rc = kUsage;
          return;
        }
        try {
          double native = 0;
          const auto f = read_bvh_frames((*paths)[0], *fps, *scale, &native, nullptr);
          write_frames((*paths)[1], f);
          spdlog::info("bvh2joints: {} frames at {} fps (from {:.1f} fps) written to {}", f.size(), *fps, native, (*paths)[1]);
        } catch (const std::exception& e) {
          spdlog::error("{}", e.what());
          rc = kDataErr;
        }
        return;
      }
      std::vector<std::string> files;
      for (const auto& p : *paths) {
        if (fs::is_directory(p)) {
          for (const auto& e : fs::directory_iterator(p))
            if (e.path().extension() == ".bvh") files.push_back(e.path().string());
        } else {
          files.push_back(p);
        }
      }
      std::sort(files.begin(), files.end());
      std::cout << "| file | dataset | frames (20 fps) | source fps | standing height (m) | feet above floor (m) | left hip/shoulders on +X |\n"
                   "|---|---|---|---|---|---|---|\n";
      int ok = 0, bad = 0;
      double hmin = 1e9, hmax = 0;
      for (const auto& file : files) {
        try {
          double native = 0;
          std::string dataset;
          const auto f = read_bvh_frames(file, *fps, *scale, &native, &dataset);
          const BodySummary s = summarise(f);
          std::cout << fmt::format("| {} | {} | {} | {:.1f} | {:.3f} | {:.3f} | {} |\n", fs::path(file).filename().string(), dataset,
                                   f.size(), native, s.height, s.feet, s.left_on_left ? "yes" : "NO");
          hmin = std::min(hmin, s.height);
          hmax = std::max(hmax, s.height);
          s.left_on_left ? ++ok : ++bad;
        } catch (const std::exception& e) {
          std::cout << fmt::format("| {} | error: {} | | | | | |\n", fs::path(file).filename().string(), e.what());
          ++bad;
        }
      }
      std::cout << fmt::format("\n{} files, {} with left joints on the left, standing height (head joint above the floor) "
                               "{:.2f}-{:.2f} m\n",
                               files.size(), ok, hmin, hmax);
      if (bad) rc = kDataErr;
    });
  }
  {
    auto* cmd = app.add_subcommand("joints2bvh", "joints (T,22,3) .npy → BVH (Y-up metres, for Blender)");
    auto in = std::make_shared<std::string>(), out = std::make_shared<std::string>();
    auto fps = std::make_shared<double>(20.0);
    cmd->add_option("joints", *in, "(T,22,3) .npy")->required();
    cmd->add_option("out", *out, ".bvh")->required();
    cmd->add_option("--fps", *fps, "frame rate of the joints")->capture_default_str();
    cmd->callback([in, out, fps, &rc] {
      try {
        const auto f = eval::read_motion(*in);
        motion::write_bvh(*out, f, *fps);
        spdlog::info("joints2bvh: {} frames written to {}", f.size(), *out);
        rc = kOk;
      } catch (const std::exception& e) {
        spdlog::error("{}", e.what());
        rc = kDataErr;
      }
    });
  }
}

}  // namespace pr::cli
