#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "nodes/io/csv.hpp"  // DataError
#include "nodes/node.hpp"    // ConfigError

namespace pr::cli {

int report_errors(const std::string& what, const std::function<int()>& body) {
  try {
    return body();
  } catch (const ConfigError& e) {
    spdlog::error("{}: {}", what, e.what());
    return kUsage;
  } catch (const std::invalid_argument& e) {
    spdlog::error("{}: {}", what, e.what());
    return kUsage;
  } catch (const DataError& e) {
    spdlog::error("{}: {}", what, e.what());
    return kDataErr;
  } catch (const std::exception& e) {
    spdlog::error("{}: {}", what, e.what());
    return kSoftware;
  }
}

}  // namespace pr::cli
