#include "util/scenario_util.hpp"

#include <cstdlib>
#include <filesystem>
#include <map>
#include <sys/wait.h>

#include <gtest/gtest.h>

#include "util/test_util.hpp"

namespace fs = std::filesystem;

namespace pr::test {

std::string scenario(const std::string& name, double seconds, int objects, std::uint64_t seed) {
  sim::ScenarioOptions o;
  o.duration_s = seconds;
  o.objects = objects;
  o.seed = seed;
  return scenario(name, o);
}

std::string scenario(const std::string& name, sim::ScenarioOptions options) {
  return scenario_in(temp_dir("scenarios-" + name), name, std::move(options));
}

std::string scenario_in(const std::string& folder, const std::string& name, sim::ScenarioOptions options) {
  const bool bvh = options.layout == sim::ScenarioLayout::kBvh;
  options.out_dir = fs::path(folder) / (bvh ? name + ".bvh" : name);
  sim::write_scenario(options);
  return options.out_dir;
}

std::map<std::string, std::string> folder_contents(const std::string& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out[fs::relative(e.path(), dir).string()] = read_text(e.path().string());
  return out;
}

void expect_same_folder(const std::string& expected, const std::string& actual) {
  const auto x = folder_contents(expected), y = folder_contents(actual);
  EXPECT_EQ(x.size(), y.size()) << expected << " vs " << actual;
  for (const auto& [name, bytes] : x) {
    const auto it = y.find(name);
    if (it == y.end()) ADD_FAILURE() << actual << " lacks " << name;
    else EXPECT_TRUE(it->second == bytes) << name << " differs";
  }
}

int run_binary(const std::string& args, const std::string& log) {
  const std::string cmd = std::string(PR_BINARY) + " " + args + " >" + log + " 2>&1";
  int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

}  // namespace pr::test
