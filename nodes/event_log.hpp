#pragma once
// event_log — writes events, primes, discards, sequences and errors as JSON lines (one object per
// line) to a file or stdout, and passes everything on. For live pick/put intent detection and for
// looking inside a graph.
//
// Parameters: file = - (stdout), kinds = event,prime,discard,sequence,error
#include <cstdio>
#include <set>

#include "nodes/node.hpp"

namespace pr {

class EventLog : public Node {
 public:
  explicit EventLog(const Params& p);
  ~EventLog() override;
  std::string type() const override { return "event_log"; }
  void process(const Envelope& in, Emitter& out) override;

 private:
  std::FILE* f_ = nullptr;
  bool own_ = false;
  std::set<std::string> kinds_;
};

}  // namespace pr
