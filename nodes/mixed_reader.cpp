#include "nodes/mixed_reader.hpp"

#include <fmt/format.h>
#include <map>

#include "nodes/adt_reader.hpp"
#include "nodes/bvh_reader.hpp"
#include "nodes/hdepic_reader.hpp"
#include "nodes/hot3d_reader.hpp"
#include "nodes/mps_reader.hpp"

namespace pr {

bool is_format(const std::string& name) {
  return name == "adt" || name == "hot3d" || name == "mps" || name == "hdepic" || name == "bvh";
}

std::pair<std::string, std::string> split_format_prefix(const std::string& path) {
  const auto colon = path.find(':');
  if (colon == std::string::npos || !is_format(path.substr(0, colon))) return {"", path};
  return {path.substr(0, colon), path.substr(colon + 1)};
}

std::vector<Recording> open_mixed(const Params& p) {
  const auto paths = p.list("path");
  p.check_all_used("mixed_reader");
  if (paths.empty()) throw ConfigError("mixed_reader: path= is required");
  std::vector<std::string> formats;                    // in order of first appearance
  std::map<std::string, std::string> paths_of_format;  // format → comma list
  for (const auto& entry : paths) {
    const auto [format, path] = split_format_prefix(entry);
    if (format.empty())
      throw ConfigError(fmt::format("mixed_reader: {} has no format prefix (adt:, hot3d:, mps:, hdepic: or bvh:)", entry));
    if (path.empty()) throw ConfigError(fmt::format("mixed_reader: {} names no path", entry));
    std::string& list = paths_of_format[format];
    if (list.empty()) formats.push_back(format);
    list += (list.empty() ? "" : ",") + path;
  }
  std::vector<Recording> out;
  for (const auto& format : formats) {
    Params fp;
    fp.set("path", paths_of_format[format]);
    std::vector<Recording> recs = format == "adt"      ? open_adt(fp)
                                  : format == "hot3d"  ? open_hot3d(fp)
                                  : format == "mps"    ? open_mps(fp)
                                  : format == "hdepic" ? open_hdepic(fp)
                                                       : open_bvh(fp);
    for (auto& r : recs) out.push_back(std::move(r));
  }
  return out;
}

}  // namespace pr
