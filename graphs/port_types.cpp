#include "graphs/port_types.hpp"

#include <algorithm>
#include <fmt/format.h>
#include <set>

#include "graphs/graph_check.hpp"
#include "graphs/registry.hpp"

namespace pr {

// ---- KindSet ----------------------------------------------------------------------------------

const std::vector<MsgType>& all_kinds() {
  static const std::vector<MsgType> k = {
      MsgType::kStreamInfo, MsgType::kObjectInfo, MsgType::kPose,     MsgType::kGazeSample, MsgType::kGazeRay,
      MsgType::kObjectState, MsgType::kBody,      MsgType::kHand,     MsgType::kEvent,      MsgType::kPrime,
      MsgType::kDiscard,    MsgType::kSequence,   MsgType::kGenerated, MsgType::kEndOfStream, MsgType::kError};
  return k;
}

namespace {
std::uint32_t bit(MsgType t) {
  const auto& k = all_kinds();
  const auto it = std::find(k.begin(), k.end(), t);
  return it == k.end() ? 0u : 1u << static_cast<unsigned>(it - k.begin());
}
}  // namespace

KindSet::KindSet(std::initializer_list<MsgType> kinds) {
  for (MsgType t : kinds) bits_ |= bit(t);
}

KindSet KindSet::any() {
  KindSet s;
  for (MsgType t : all_kinds()) s.bits_ |= bit(t);
  return s;
}

bool KindSet::has(MsgType t) const { return (bits_ & bit(t)) != 0; }
bool KindSet::is_any() const { return *this == any(); }

std::vector<MsgType> KindSet::kinds() const {
  std::vector<MsgType> out;
  for (MsgType t : all_kinds())
    if (has(t)) out.push_back(t);
  return out;
}

std::string kind_name(MsgType t) {
  switch (t) {
    case MsgType::kStreamInfo: return "StreamInfo";
    case MsgType::kObjectInfo: return "ObjectInfoBatch";
    case MsgType::kPose: return "PoseBatch";
    case MsgType::kGazeSample: return "GazeSampleBatch";
    case MsgType::kGazeRay: return "GazeRayBatch";
    case MsgType::kObjectState: return "ObjectStateBatch";
    case MsgType::kBody: return "BodyBatch";
    case MsgType::kHand: return "HandBatch";
    case MsgType::kEvent: return "EventBatch";
    case MsgType::kPrime: return "Prime";
    case MsgType::kDiscard: return "Discard";
    case MsgType::kSequence: return "Sequence";
    case MsgType::kGenerated: return "GeneratedSequence";
    case MsgType::kEndOfStream: return "EndOfStream";
    case MsgType::kError: return "ErrorReport";
  }
  return "unknown";
}

std::string kinds_text(const KindSet& k, const std::string& sep) {
  if (k.is_any()) return "any";
  if (k.empty()) return "nothing";
  std::string s;
  for (MsgType t : k.kinds()) s += (s.empty() ? "" : sep) + kind_name(t);
  return s;
}

KindSet control_kinds() { return {MsgType::kStreamInfo, MsgType::kEndOfStream, MsgType::kError}; }

// ---- Ports ------------------------------------------------------------------------------------

Ports Ports::node() {
  Ports p;
  p.known = true;
  return p;
}

Ports Ports::emitting(KindSet kinds) {
  Ports p;
  p.known = true;
  p.source = true;
  p.forwards = false;
  p.emits = kinds;
  return p;
}

Ports Ports::sink() {
  Ports p = node();
  p.forwards = false;
  return p;
}

Ports& Ports::need(KindSet any_of) {
  needs.push_back(any_of);
  return *this;
}
Ports& Ports::want(KindSet any_of, std::string without) {
  wants.emplace_back(any_of, std::move(without));
  return *this;
}
Ports& Ports::add(KindSet kinds) {
  adds |= kinds;
  return *this;
}
Ports& Ports::drop(KindSet kinds) {
  drops |= kinds;
  return *this;
}
Ports& Ports::narrowed_by(std::function<KindSet(const Params&)> f) {
  emits_with = std::move(f);
  return *this;
}

KindSet Ports::emits_for(const Params& p) const {
  if (!emits_with) return emits;
  try {
    return emits_with(p) & emits;
  } catch (const std::exception&) {
    return emits;  // a bad parameter is the node's own error to report, when it opens
  }
}

const Ports* ports_of(const std::string& type) {
  const NodeDoc* d = Registry::instance().doc(type);
  return d && d->ports.known ? &d->ports : nullptr;
}

// ---- Messages ---------------------------------------------------------------------------------


namespace {

/// "gaze_projector at column 17" (same line as `ref`), "... at line 2, column 3", "... at f:2:3",
/// or "gaze_projector (element 2)".
std::string named_at(const GraphSpec& spec, std::size_t i, std::size_t ref) {
  const NodeSpec& n = spec.nodes[i];
  const SourcePos& p = n.pos;
  const SourcePos& r = spec.nodes[ref].pos;
  if (p.line == 0) return fmt::format("{} (element {})", element_label(n), i + 1);
  if (p.file == r.file && p.line == r.line) return fmt::format("{} at column {}", element_label(n), p.column);
  return fmt::format("{} at {}", element_label(n), p.str());
}

std::string join(const std::vector<std::string>& v, const std::string& sep, const std::string& last_sep) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) s += (i == 0 ? "" : i + 1 == v.size() ? last_sep : sep) + v[i];
  return s;
}

struct Topology {
  std::vector<std::vector<std::size_t>> preds, succs;
};

Topology topology(const GraphSpec& spec) {
  Topology t;
  t.preds.resize(spec.nodes.size());
  t.succs.resize(spec.nodes.size());
  for (const auto& e : spec.all_edges()) {
    if (e.from >= spec.nodes.size() || e.to >= spec.nodes.size()) continue;
    if (std::find(t.preds[e.to].begin(), t.preds[e.to].end(), e.from) == t.preds[e.to].end()) {
      t.preds[e.to].push_back(e.from);
      t.succs[e.from].push_back(e.to);
    }
  }
  return t;
}

/// "(its input: gaze_projector at column 17, from adt_reader at column 1)".
std::string upstream_text(const GraphSpec& spec, const Topology& t, std::size_t i) {
  const auto& preds = t.preds[i];
  if (preds.empty()) return "(it has no input)";
  // Roots (elements without an input) among i's ancestors, in graph order.
  std::vector<bool> seen(spec.nodes.size(), false);
  std::vector<std::size_t> stack(preds.begin(), preds.end());
  while (!stack.empty()) {
    const std::size_t u = stack.back();
    stack.pop_back();
    if (seen[u]) continue;
    seen[u] = true;
    for (std::size_t p : t.preds[u]) stack.push_back(p);
  }
  std::vector<std::string> direct, roots;
  for (std::size_t p : preds) direct.push_back(named_at(spec, p, i));
  for (std::size_t u = 0; u < spec.nodes.size(); ++u)
    if (seen[u] && t.preds[u].empty() && std::find(preds.begin(), preds.end(), u) == preds.end())
      roots.push_back(named_at(spec, u, i));
  std::string s = fmt::format("({}: {}", preds.size() == 1 ? "its input" : "its inputs", join(direct, ", ", " and "));
  if (!roots.empty()) s += ", from " + join(roots, ", ", " and ");
  return s + ")";
}

std::string group_text(const KindSet& g) { return join([&] {
    std::vector<std::string> v;
    for (MsgType k : g.kinds()) v.push_back(kind_name(k));
    return v;
  }(), ", ", " or "); }

/// What could provide a group: the registered nodes that add one of its kinds, else the sources
/// that emit one (not those that emit anything).
std::string remedy(const KindSet& group, const std::string& self) {
  std::vector<std::string> nodes, sources;
  for (const NodeDoc& d : Registry::instance().docs()) {
    if (!d.ports.known || d.name == self) continue;
    if (d.ports.source) {
      if (!d.ports.emits.is_any() && !(d.ports.emits & group).empty()) sources.push_back(d.name);
    } else if (!(d.ports.adds & group).empty()) {
      nodes.push_back(d.name);
    }
  }
  if (!nodes.empty()) return join(nodes, ", ", " or ");
  if (!sources.empty()) return "a source that emits it (" + join(sources, ", ", " or ") + ")";
  return {};
}

}  // namespace

PortReport analyse_ports(const GraphSpec& spec) {
  const std::size_t n = spec.nodes.size();
  PortReport r;
  r.in.assign(n, {});
  r.out.assign(n, {});
  r.checked.assign(n, false);
  r.failed.assign(n, false);
  r.warned.assign(n, false);
  r.notes.assign(n, {});
  const Topology t = topology(spec);
  std::vector<const Ports*> ports(n);
  for (std::size_t i = 0; i < n; ++i) {
    ports[i] = ports_of(spec.nodes[i].type);
    r.checked[i] = ports[i] != nullptr;
  }

  // Kahn order (what a cycle leaves out comes after, in index order), then passes to a fixpoint:
  // out = f(in) is monotone, so this ends; a DAG needs one pass.
  std::vector<std::size_t> order, indegree(n);
  for (std::size_t i = 0; i < n; ++i) indegree[i] = t.preds[i].size();
  for (std::size_t i = 0; i < n; ++i)
    if (indegree[i] == 0) order.push_back(i);
  for (std::size_t k = 0; k < order.size(); ++k)
    for (std::size_t s : t.succs[order[k]])
      if (--indegree[s] == 0) order.push_back(s);
  std::vector<bool> ordered(n, false);
  for (std::size_t i : order) ordered[i] = true;
  for (std::size_t i = 0; i < n; ++i)
    if (!ordered[i]) order.push_back(i);

  const KindSet error_kind{MsgType::kError};
  for (std::size_t pass = 0; pass <= n; ++pass) {
    bool changed = false;
    for (std::size_t i : order) {
      KindSet in;
      for (std::size_t p : t.preds[i]) in |= r.out[p];
      KindSet out;
      const Ports* p = ports[i];
      if (!p) out = KindSet::any();
      else if (p->source) out = p->emits_for(spec.nodes[i].params) | error_kind;
      else {
        // An element that lacks a kind is taken to have had it, so that only the first element
        // that lacks something is reported, not everything after it.
        KindSet had = in;
        for (const KindSet& g : p->needs)
          if ((in & g).empty()) had |= g;
        out = (p->forwards ? had - p->drops : KindSet{}) | p->adds | error_kind;
      }
      if (!(in == r.in[i]) || !(out == r.out[i])) changed = true;
      r.in[i] = in;
      r.out[i] = out;
    }
    if (!changed) break;
  }

  for (std::size_t i : order) {
    const Ports* p = ports[i];
    if (!p || p->source) continue;
    const NodeSpec& node = spec.nodes[i];
    std::vector<KindSet> missing;
    for (const KindSet& g : p->needs)
      if ((r.in[i] & g).empty()) missing.push_back(g);
    if (!missing.empty()) {
      std::vector<std::string> groups, fixes;
      for (const KindSet& g : missing) {
        groups.push_back(group_text(g));
        const std::string fix = remedy(g, node.type);
        if (!fix.empty()) fixes.push_back(missing.size() == 1 ? fix : fix + " (for " + group_text(g) + ")");
      }
      std::string msg = fmt::format("{}: {} needs {}, which nothing upstream emits {}", element_where(spec, i),
                                    element_label(node), join(groups, ", ", " and "), upstream_text(spec, t, i));
      if (!fixes.empty()) msg += "; put " + join(fixes, ", ", " and ") + " before it";
      r.errors.push_back(msg);
      r.notes[i].push_back(msg);
      r.failed[i] = true;
    }
    for (const auto& [g, why] : p->wants) {
      if (!(r.in[i] & g).empty()) continue;
      r.warnings.push_back(fmt::format("{}: {}: no {} reaches it {}: {}", element_where(spec, i), element_label(node),
                                       group_text(g), upstream_text(spec, t, i), why));
      r.notes[i].push_back(r.warnings.back());
      r.warned[i] = true;
    }
  }
  return r;
}

void check_types(const GraphSpec& spec) {
  const PortReport r = analyse_ports(spec);
  if (r.errors.empty()) return;
  std::string msg;
  for (const auto& e : r.errors) msg += (msg.empty() ? "" : "\n") + e;
  throw ConfigError(msg);
}

}  // namespace pr
