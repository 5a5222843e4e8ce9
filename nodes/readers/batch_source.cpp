#include "nodes/readers/batch_source.hpp"

namespace pr {

Envelope error_envelope(const std::string& node, const std::string& where, const std::string& message, TimeNs t,
                        bool fatal) {
  return make_envelope(0, 0, t, ErrorReport{node, where, message, fatal});
}

bool ParallelSource::next(Envelope& out) {
  while (ready_.empty()) {
    if (done_) return false;
    RawChunk c;
    c.index = index_++;
    const bool more = read_chunk(c);
    std::vector<Envelope> ordered;
    std::unique_ptr<ParsedChunk> parsed;
    if (more) parsed = parse_chunk(c);
    order_chunk(parsed.get(), !more || c.last, ordered);
    for (auto& e : ordered) ready_.push_back(std::move(e));
    if (!more || c.last) done_ = true;
  }
  out = std::move(ready_.front());
  ready_.pop_front();
  return true;
}

}  // namespace pr
