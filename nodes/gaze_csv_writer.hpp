#pragma once
// gaze_csv_writer — writes every world gaze ray of a stream as CSV, then passes everything on.
//
// Input:  GazeRayBatch (and StreamInfo/EndOfStream for naming and closing); all forwarded.
// Output: the file `file` with header t_s,ox,oy,oz,dx,dy,dz,depth_m (t_s: seconds on the device
//         clock; origin/direction in the recording's native world frame; depth empty if unknown).
//         "{recording}" in the name is replaced by the recording id. Written to a temp name and
//         renamed at the end of the stream.
// Parameters: file (required)
#include <cstdio>
#include <unordered_map>

#include "nodes/node.hpp"

namespace pr {

class GazeCsvWriter : public Node {
 public:
  explicit GazeCsvWriter(const Params& p);
  ~GazeCsvWriter() override;
  std::string type() const override { return "gaze_csv_writer"; }
  void process(const Envelope& in, Emitter& out) override;

 private:
  struct File {
    std::string path, tmp;
    std::FILE* f = nullptr;
    std::int64_t rows = 0;
  };
  void close(File& f, bool keep);

  std::string pattern_;
  std::unordered_map<StreamId, File> files_;
  std::string line_;
};

}  // namespace pr
