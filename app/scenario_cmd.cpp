// primereach scenario | demo | bench — placeholders until their code lands in this change.
#include "app/cli.hpp"
namespace pr::cli {
void add_scenario(CLI::App&, int&) {}
void add_demo(CLI::App&, int&) {}
void add_bench(CLI::App&, int&) {}
}  // namespace pr::cli
