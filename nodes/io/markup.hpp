#pragma once
// Text placed in HTML, SVG or XML (the viewer page's title, the sensitivity plot's labels).
#include <string>

namespace pr {

/// `s` with & < > " and ' replaced by entities: safe as element text and as a quoted attribute.
inline std::string escape_markup(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

}  // namespace pr
