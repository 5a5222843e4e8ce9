#include "graphs/graph_dot.hpp"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <sstream>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include "graphs/port_types.hpp"
#include "graphs/registry.hpp"
#include "nodes/io/csv.hpp"

extern char** environ;

namespace pr {
namespace {

/// Text inside an HTML-like label.
std::string html(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&': o += "&amp;"; break;
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '"': o += "&quot;"; break;
      case '\'': o += "&#39;"; break;
      case '\n': o += "&#92;n"; break;  // a newline in a value shows as \n
      case '\r': o += "&#92;r"; break;
      case '\t': o += ' '; break;
      default: o += c;
    }
  }
  return o;
}

/// A double-quoted dot string (tooltips).
std::string dot_string(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') o += '\\';
    if (c == '\n') { o += "\\n"; continue; }
    o += c;
  }
  return o + "\"";
}

/// Long values (paths) keep their ends: "/very/long/.../recording".
std::string shorten(const std::string& v, std::size_t max = 40) {
  if (v.size() <= max) return v;
  const std::size_t keep = (max - 3) / 2;
  return v.substr(0, keep) + "..." + v.substr(v.size() - keep);
}

std::string edge_label(const KindSet& flowing, const KindSet& added) {
  if (flowing.is_any()) return "<<I>any</I>>";
  const KindSet shown = flowing - control_kinds();
  if (shown.empty()) return {};
  std::string s;
  int on_line = 0;
  for (MsgType k : shown.kinds()) {
    if (on_line == 3) {
      s += "<BR/>";
      on_line = 0;
    } else if (!s.empty()) {
      s += ", ";
    }
    s += added.has(k) ? "<B>" + kind_name(k) + "</B>" : kind_name(k);
    ++on_line;
  }
  return "<" + s + ">";
}

}  // namespace

std::string to_dot(const GraphSpec& spec) {
  const PortReport r = analyse_ports(spec);
  const Registry& reg = Registry::instance();
  // Each element's own messages (matching every message against every element's place was
  // quadratic: the graph_spec fuzzer's 9 KB input of 550 elements took 0.26 s, twice that 3.3×).
  const std::vector<std::vector<std::string>>& messages = r.notes;

  std::ostringstream o;
  o << "digraph primereach {\n"
    << "  graph [rankdir=TB, fontname=\"Helvetica\", nodesep=0.4, ranksep=0.35, labelloc=b, labeljust=l,\n"
    << "         label=<<FONT POINT-SIZE=\"8\" COLOR=\"#6b7280\">edges: the kinds that can flow (StreamInfo, "
       "EndOfStream and ErrorReport flow on every edge)<BR ALIGN=\"LEFT\"/><B>bold</B>: added by the element "
       "above; green: sources; double outline: shared by all streams<BR ALIGN=\"LEFT\"/></FONT>>];\n"
    << "  node [fontname=\"Helvetica\", fontsize=10, margin=\"0.14,0.05\", color=\"#374151\"];\n"
    << "  edge [fontname=\"Helvetica\", fontsize=8, color=\"#6b7280\", fontcolor=\"#374151\", arrowsize=0.7];\n";

  for (std::size_t i = 0; i < spec.nodes.size(); ++i) {
    const NodeSpec& n = spec.nodes[i];
    const NodeDoc* d = reg.doc(n.type);
    const bool source = d ? (d->kind == "reader" || d->kind == "source") : false;
    const bool shared = d && !source && d->placement == Placement::kShared;
    std::string label = n.name.empty() ? "" : html(n.name) + ": ";
    label += "<B>" + html(n.type) + "</B>";
    if (!n.params.values().empty()) {
      label += "<FONT POINT-SIZE=\"8\">";
      for (const auto& [k, v] : n.params.values()) label += "<BR/>" + html(k) + "=" + html(shorten(v));
      label += "</FONT>";
    }
    const std::string placement = !d ? "unknown type" : source ? (d->kind == "reader" ? "reader" : "source")
                                  : !r.checked[i]                 ? "unchecked ports"
                                  : shared                        ? "shared by all streams"
                                                                  : "per stream";
    label += "<BR/><FONT POINT-SIZE=\"7\" COLOR=\"#6b7280\"><I>" + placement + "</I></FONT>";

    std::string style;
    std::string shape, fill;
    if (source) {
      shape = "invhouse";
      style = "filled";
      fill = "#d1fae5";
    } else if (shared) {
      shape = "box";
      style = "filled";
      fill = "#fef3c7";
    } else {
      shape = "box";
      style = "rounded,filled";
      fill = "#e0e7ff";
    }
    if (!r.checked[i] && !source) style += ",dashed";
    o << "  n" << i << " [shape=" << shape << ", style=\"" << style << "\", fillcolor=\"" << fill << "\"";
    if (shared) o << ", peripheries=2";
    if (r.failed[i]) o << ", color=\"#dc2626\", penwidth=2";
    else if (r.warned[i]) o << ", color=\"#d97706\", penwidth=1.5";
    if (!messages[i].empty()) {
      std::string tip;
      for (const auto& m : messages[i]) tip += (tip.empty() ? "" : "\n") + m;
      o << ", tooltip=" << dot_string(tip);
    }
    o << ", label=<" << label << ">];\n";
  }

  for (const auto& e : spec.all_edges()) {
    if (e.from >= spec.nodes.size() || e.to >= spec.nodes.size()) continue;
    const Ports* p = ports_of(spec.nodes[e.from].type);
    const KindSet added = !p ? KindSet{} : p->source ? r.out[e.from] : p->adds;
    const std::string label = edge_label(r.on_edge(e), added);
    o << "  n" << e.from << " -> n" << e.to;
    if (!label.empty()) o << " [label=" << label << "]";
    o << ";\n";
  }
  o << "}\n";
  return o.str();
}

bool have_graphviz() {
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/bin:/bin";
  std::size_t begin = 0;
  while (begin <= dirs.size()) {
    std::size_t end = dirs.find(':', begin);
    if (end == std::string::npos) end = dirs.size();
    const std::string dir = dirs.substr(begin, end - begin);
    const std::string candidate = (dir.empty() ? std::string(".") : dir) + "/dot";
    if (::access(candidate.c_str(), X_OK) == 0) return true;
    begin = end + 1;
  }
  return false;
}

void write_svg(const std::string& dot_text, const std::string& out) {
  namespace fs = std::filesystem;
  if (!have_graphviz())
    throw ConfigError(
        "Graphviz's `dot` is not installed (not on PATH), so no SVG can be drawn: install the Debian package "
        "graphviz (scripts/install-deps.sh does), or print the dot text and render it elsewhere");
  const std::string base = fmt::format("{}.tmp-{}", out, ::getpid());
  const std::string dot_file = base + ".dot", svg_file = base + ".svg", err_file = base + ".err";
  {
    std::ofstream f(dot_file, std::ios::binary);
    f << dot_text;
    f.close();
    if (!f) {
      std::error_code ec;
      fs::remove(dot_file, ec);
      throw DataError(out, fmt::format("cannot write beside it ({})", std::strerror(errno)));
    }
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, err_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<std::string> args = {"dot", "-Tsvg", "-o", svg_file, dot_file};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int spawned = posix_spawnp(&pid, "dot", &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  int status = 0;
  if (spawned == 0)
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
  std::string err;
  {
    std::ifstream f(err_file);
    std::stringstream ss;
    ss << f.rdbuf();
    err = ss.str();
    while (!err.empty() && (err.back() == '\n' || err.back() == ' ')) err.pop_back();
  }
  std::error_code ec;
  fs::remove(dot_file, ec);
  fs::remove(err_file, ec);
  if (spawned != 0) {
    fs::remove(svg_file, ec);
    if (spawned == ENOENT)
      throw ConfigError("Graphviz's `dot` is not installed (not on PATH): install the Debian package graphviz");
    throw DataError(out, fmt::format("cannot run dot: {}", std::strerror(spawned)));
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    fs::remove(svg_file, ec);
    throw DataError(out, fmt::format("dot -Tsvg failed ({}){}",
                                     WIFEXITED(status) ? fmt::format("exit {}", WEXITSTATUS(status)) : "killed",
                                     err.empty() ? "" : ": " + err));
  }
  fs::rename(svg_file, out, ec);
  if (ec) {
    const std::string why = ec.message();
    fs::remove(svg_file, ec);
    throw DataError(out, "cannot rename the SVG into place: " + why);
  }
}

}  // namespace pr
