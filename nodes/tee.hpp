#pragma once
// tee — every message to every branch: a graph's fork made visible (gst-launch's tee). Any element
// with several successors sends each of them every message; tee names the fork so that branches
// can start from `NAME.`.
//
// Input:  anything. Output: the same envelopes, unchanged, to each successor.
// Placement: per stream (a fork before the shared writers: one instance per recording); after a
//            shared element it is shared like everything downstream of one.
// Parameters: none.
// Example: adt_reader path=rec ! gaze_projector ! t: tee ! gaze_csv_writer file=g.csv
//            t. ! in_hand_detector ! prime_detector ! sequence_cutter ! dataset_writer out=ds
#include "nodes/node.hpp"

namespace pr {

class Tee : public Node {
 public:
  explicit Tee(const Params& p);
  std::string type() const override { return "tee"; }
  void process(const Envelope& in, Emitter& out) override { out.emit(in); }
};

}  // namespace pr
