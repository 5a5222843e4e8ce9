// merge_sorted_runs: one ascending sequence from ascending runs, opening a run only when its first
// key can be next (so runs that do not overlap are read one at a time).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <random>

#include "nodes/io/sorted_merge.hpp"

namespace pr {
namespace sorted_merge_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

std::string fmt_key(int run, int k) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "rec%03d_%d", run, k);
  return buf;
}

struct Counter {
  int open = 0, max_open = 0;
};

class VectorRun : public SortedRun {
 public:
  VectorRun(std::vector<std::string> keys, Counter& c) : keys_(std::move(keys)), c_(c) {
    c_.max_open = std::max(c_.max_open, ++c_.open);
  }
  ~VectorRun() override { --c_.open; }
  bool next(std::string& key, std::string& item) override {
    if (i_ == keys_.size()) return false;
    key = keys_[i_];
    item = "item:" + keys_[i_++];
    return true;
  }

 private:
  std::vector<std::string> keys_;
  std::size_t i_ = 0;
  Counter& c_;
};

std::vector<std::string> merge(const std::vector<std::vector<std::string>>& runs, Counter& c) {
  std::vector<PendingRun> pending;
  for (const auto& r : runs)
    pending.push_back({r.front(), [r, &c] { return std::make_unique<VectorRun>(r, c); }});
  std::vector<std::string> out;
  merge_sorted_runs(std::move(pending), [&](const std::string& key, std::string& item) {
    EXPECT_EQ(item, "item:" + key);
    out.push_back(key);
  });
  return out;
}

TEST(SortedMerge, InterleavedRunsComeOutInOrder) {
  std::mt19937 rng(7);
  std::vector<std::vector<std::string>> runs(9);
  std::vector<std::string> all;
  for (int i = 0; i < 500; ++i) {
    const std::string k = std::to_string(100000 + static_cast<int>(rng() % 900000));
    runs[rng() % runs.size()].push_back(k);
    all.push_back(k);
  }
  for (auto& r : runs) std::sort(r.begin(), r.end());
  std::sort(all.begin(), all.end());
  Counter c;
  EXPECT_EQ(merge(runs, c), all);  // duplicates kept, in order
  EXPECT_EQ(c.open, 0);
}

TEST(SortedMerge, RunsThatDoNotOverlapAreOpenedOneAtATime) {
  std::vector<std::vector<std::string>> runs;
  std::vector<std::string> all;
  for (int r = 0; r < 200; ++r) {  // given in reverse order
    std::vector<std::string> keys;
    for (int k = 0; k < 5; ++k) keys.push_back(fmt_key(199 - r, k));
    runs.push_back(keys);
  }
  for (int r = 0; r < 200; ++r)
    for (int k = 0; k < 5; ++k) all.push_back(fmt_key(r, k));
  Counter c;
  EXPECT_EQ(merge(runs, c), all);
  EXPECT_EQ(c.max_open, 1);
}

TEST(SortedMerge, APrefixRecordingOverlapsOnlyItsNeighbour) {
  // Recording "a" (keys 1 and right@9) and recording "a_left" interleave; "b" does not.
  Counter c;
  const auto out = merge({{"ds_a_1", "ds_a_right@9"}, {"ds_a_left_1", "ds_a_left_2"}, {"ds_b_1"}}, c);
  EXPECT_EQ(out, (std::vector<std::string>{"ds_a_1", "ds_a_left_1", "ds_a_left_2", "ds_a_right@9", "ds_b_1"}));
  EXPECT_EQ(c.max_open, 2);
}

}  // namespace sorted_merge_test
}  // namespace pr
