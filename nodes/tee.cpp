#include "nodes/tee.hpp"

namespace pr {

Tee::Tee(const Params& p) { p.check_all_used("tee"); }

}  // namespace pr
