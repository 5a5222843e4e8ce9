#include "nodes/gaze_csv_writer.hpp"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "nodes/io/atomic_file.hpp"

namespace pr {

GazeCsvWriter::GazeCsvWriter(const Params& p) : pattern_(p.required("file")) { p.check_all_used(type()); }

GazeCsvWriter::~GazeCsvWriter() {
  for (auto& [sid, f] : files_) close(f, false);
}

void GazeCsvWriter::close(File& f, bool keep) {
  if (!f.f) return;
  bool ok = std::fclose(f.f) == 0;
  f.f = nullptr;
  if (keep && ok) {
    if (std::rename(f.tmp.c_str(), f.path.c_str()) != 0)
      throw std::runtime_error(fmt::format("{}: cannot rename into place ({})", f.path, std::strerror(errno)));
    spdlog::info("gaze_csv_writer: {} rays written to {}", f.rows, f.path);
  } else {
    std::remove(f.tmp.c_str());
    if (keep) throw std::runtime_error(fmt::format("{}: write failed", f.path));
  }
}

void GazeCsvWriter::process(const Envelope& in, Emitter& out) {
  const StreamId sid = in.header.stream;
  switch (in.type()) {
    case MsgType::kStreamInfo: {
      File& f = files_[sid];
      close(f, false);
      f.path = pattern_;
      auto pos = f.path.find("{recording}");
      if (pos != std::string::npos) f.path.replace(pos, 11, in.get<StreamInfo>()->recording);
      auto parent = std::filesystem::path(f.path).parent_path();
      if (!parent.empty()) std::filesystem::create_directories(parent);
      f.tmp = temp_name_for(f.path);
      f.f = std::fopen(f.tmp.c_str(), "wb");
      if (!f.f) throw std::runtime_error(fmt::format("{}: cannot create ({})", f.tmp, std::strerror(errno)));
      std::fputs("t_s,ox,oy,oz,dx,dy,dz,depth_m\n", f.f);
      f.rows = 0;
      break;
    }
    case MsgType::kGazeRay: {
      auto it = files_.find(sid);
      if (it == files_.end() || !it->second.f) break;
      File& f = it->second;
      line_.clear();
      for (const auto& r : in.get<GazeRayBatch>()->samples) {
        // t in seconds with ns resolution; the integer split keeps it exact for any clock value.
        const TimeNs a = r.t < 0 ? -r.t : r.t;
        fmt::format_to(std::back_inserter(line_), "{}{}.{:09d},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},",
                       r.t < 0 ? "-" : "", a / 1'000'000'000, a % 1'000'000'000,
                       r.origin.x(), r.origin.y(), r.origin.z(), r.dir.x(), r.dir.y(), r.dir.z());
        if (std::isfinite(r.depth_m)) fmt::format_to(std::back_inserter(line_), "{:.9g}", r.depth_m);
        line_ += '\n';
        ++f.rows;
      }
      if (std::fwrite(line_.data(), 1, line_.size(), f.f) != line_.size())
        throw std::runtime_error(fmt::format("{}: write failed ({})", f.tmp, std::strerror(errno)));
      break;
    }
    case MsgType::kEndOfStream: {
      auto it = files_.find(sid);
      if (it != files_.end()) {
        close(it->second, true);
        files_.erase(it);
      }
      break;
    }
    default:
      break;
  }
  out.emit(in);
}

}  // namespace pr
