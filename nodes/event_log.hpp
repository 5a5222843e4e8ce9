#pragma once
// event_log — writes events, primes, discards, sequences and errors as JSON lines (one object per
// line) to a file or stdout, and passes everything on. For live pick/put intent detection and for
// looking inside a graph. Per stream; the instances of one run that name the same file share it
// (lines of different streams interleave whole, in arrival order).
//
// Parameters: file = - (stdout), kinds = event,prime,discard,sequence,error
#include <cstdio>
#include <memory>
#include <set>

#include "nodes/node.hpp"

namespace pr {

class EventLog : public Node {
 public:
  explicit EventLog(const Params& p);
  std::string type() const override { return "event_log"; }
  void process(const Envelope& in, Emitter& out) override;

 private:
  std::shared_ptr<std::FILE> f_;  // shared by the instances of one run that name the same file
  std::set<std::string> kinds_;
};

}  // namespace pr
