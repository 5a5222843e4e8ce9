#include "nodes/readers/batch_source.hpp"

namespace pr {

Envelope error_envelope(const std::string& node, const std::string& where, const std::string& message, TimeNs t,
                        bool fatal) {
  return make_envelope(0, 0, t, ErrorReport{node, where, message, fatal});
}

}  // namespace pr
