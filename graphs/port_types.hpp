#pragma once
// Port types: which payload kinds can reach each element's input, against what it needs.
//
// Every built-in element declares its ports in its NodeDoc (graphs/registry.hpp):
//   emits     a source's kinds (per format; zmq_source: any)
//   needs     groups of kinds, each "any of", every group required: prime_detector needs
//             {GazeRayBatch} and {EventBatch}, dataset_writer {Sequence or Discard}. A group that
//             nothing upstream emits is a ConfigError (check_types).
//   wants     the same, but soft: without it the node runs and does nothing useful on those
//             streams (sequence_cutter without BodyBatch cuts sequences with no frames;
//             in_hand_detector without ObjectStateBatch finds no events). A warning, not an error.
//   adds      kinds it emits of its own (prime_detector: Prime, Discard)
//   forwards  whether it passes on what it receives, less `drops` (the kinds it replaces:
//             gaze_projector turns GazeSampleBatch into GazeRayBatch); dataset_writer and
//             zmq_sink forward nothing.
// What leaves a node: (forwards ? in − drops : ∅) ∪ adds ∪ {ErrorReport} (the adapter turns a
// node's exceptions into ErrorReports); a source: emits ∪ {ErrorReport}. What reaches a node: the
// union over its predecessors (a join takes what any branch brings). An element whose need is
// not met is reported and then taken to have had it, so the elements after it are not reported
// for the same cause. A node without port info
// (a user node registered without it, or an unknown type) is unchecked: anything in, anything out.
// "Can reach" is over kinds, not streams: a kind reaches an input when some path can carry it.
#include <cstdint>
#include <functional>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "graphs/graph_spec.hpp"
#include "messages/payloads.hpp"

namespace pr {

/// A set of payload kinds (MsgType).
class KindSet {
 public:
  KindSet() = default;
  KindSet(std::initializer_list<MsgType> kinds);
  /// Every kind.
  static KindSet any();

  bool has(MsgType t) const;
  bool empty() const { return bits_ == 0; }
  bool is_any() const;
  /// The kinds in MsgType order.
  std::vector<MsgType> kinds() const;

  KindSet& operator|=(const KindSet& o) { bits_ |= o.bits_; return *this; }
  friend KindSet operator|(KindSet a, const KindSet& b) { return a |= b; }
  friend KindSet operator&(KindSet a, const KindSet& b) { a.bits_ &= b.bits_; return a; }
  friend KindSet operator-(KindSet a, const KindSet& b) { a.bits_ &= ~b.bits_; return a; }
  bool operator==(const KindSet&) const = default;

 private:
  std::uint32_t bits_ = 0;
};

/// Every MsgType, in enum order.
const std::vector<MsgType>& all_kinds();
/// The payload's C++ name, as the docs write it: "GazeRayBatch", "Prime", "EndOfStream".
std::string kind_name(MsgType t);
/// "PoseBatch, GazeSampleBatch" (joined by `sep`), "any" for every kind, "nothing" when empty.
std::string kinds_text(const KindSet& k, const std::string& sep = ", ");
/// StreamInfo, EndOfStream and ErrorReport: on every edge, left out of edge labels.
KindSet control_kinds();

/// A node's or source's port types (see the top of this file).
struct Ports {
  bool known = false;  // false: unchecked (anything in, anything out)
  bool source = false;
  KindSet emits;       // source: what it can emit
  /// Source: narrows `emits` by its parameters (mixed_reader: the formats in path=); may be empty.
  std::function<KindSet(const Params&)> emits_with;
  std::vector<KindSet> needs;                         // each any-of; all required
  std::vector<std::pair<KindSet, std::string>> wants;  // soft needs and what happens without
  KindSet adds;
  bool forwards = true;
  KindSet drops;

  /// Builders: Ports::node().need({...}).add({...}), Ports::emitting({...}), Ports::sink().
  static Ports node();
  static Ports emitting(KindSet kinds);
  /// Forwards nothing (writers at the end of a graph, network sinks).
  static Ports sink();
  Ports& need(KindSet any_of);
  Ports& want(KindSet any_of, std::string without);
  Ports& add(KindSet kinds);
  Ports& drop(KindSet kinds);
  Ports& narrowed_by(std::function<KindSet(const Params&)> f);

  /// What a source with these params emits.
  KindSet emits_for(const Params& p) const;
};

/// The type propagation over a graph, with every unmet need and want.
struct PortReport {
  std::vector<KindSet> in, out;  // per node: what can reach its input, what can leave it
  std::vector<bool> checked;     // false: unchecked (no port info)
  std::vector<std::string> errors;    // unmet needs, one message per element
  std::vector<std::string> warnings;  // unmet wants
  std::vector<bool> failed;      // per node: it has an error
  std::vector<bool> warned;      // per node: it has a warning
  std::vector<std::vector<std::string>> notes;  // per node: its errors, then its warnings
  /// What can flow on edge from → to: out[from].
  const KindSet& on_edge(const EdgeSpec& e) const { return out.at(e.from); }
};

/// The ports an element type declares (nullptr: unknown or unchecked).
const Ports* ports_of(const std::string& type);

/// Propagates kinds along spec.all_edges() and checks each element's needs and wants. Assumes the
/// graph is structurally sound (check_structure); a cycle is tolerated (fixpoint), not reported.
PortReport analyse_ports(const GraphSpec& spec);


}  // namespace pr
