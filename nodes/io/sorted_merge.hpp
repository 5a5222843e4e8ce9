#pragma once
// One ascending sequence from many ascending runs (the index entries or discard rows of merged
// shard units), holding open only the runs whose ranges overlap: a run is opened when its first
// key could be the next one out, and closed at its end. Runs that do not overlap (the usual case:
// one recording's ids share a prefix) are read one after the other, so memory stays that of a
// few runs however many there are.
#include <algorithm>
#include <functional>
#include <memory>
#include <queue>
#include <string>
#include <vector>

namespace pr {

class SortedRun {
 public:
  virtual ~SortedRun() = default;
  /// The next item and its key (keys ascend within a run); false at the end.
  virtual bool next(std::string& key, std::string& item) = 0;
};

struct PendingRun {
  std::string first_key;                          // the run's smallest key
  std::function<std::unique_ptr<SortedRun>()> open;
};

/// Calls emit(key, item) for every item of every run in ascending key order (ties: the run with
/// the smaller first key first).
inline void merge_sorted_runs(std::vector<PendingRun> runs,
                              const std::function<void(const std::string& key, std::string& item)>& emit) {
  std::stable_sort(runs.begin(), runs.end(), [](const PendingRun& a, const PendingRun& b) { return a.first_key < b.first_key; });
  struct Head {
    std::string key, item;
    std::size_t run;
  };
  auto later = [](const Head& a, const Head& b) { return a.key != b.key ? a.key > b.key : a.run > b.run; };
  std::priority_queue<Head, std::vector<Head>, decltype(later)> heads(later);
  std::vector<std::unique_ptr<SortedRun>> open(runs.size());
  std::size_t next_run = 0;
  auto pull = [&](std::size_t r) {
    Head h{{}, {}, r};
    if (open[r]->next(h.key, h.item)) heads.push(std::move(h));
    else open[r].reset();
  };
  for (;;) {
    while (next_run < runs.size() && (heads.empty() || runs[next_run].first_key <= heads.top().key)) {
      open[next_run] = runs[next_run].open();
      pull(next_run++);
    }
    if (heads.empty()) return;
    Head h = heads.top();
    heads.pop();
    emit(h.key, h.item);
    pull(h.run);
  }
}

}  // namespace pr
