#pragma once
// A FIFO with random access that reuses its storage: the per-stream histories (poses, rays, body
// frames, object frames) push at the back and drop at the front millions of times per recording,
// where std::deque would allocate and free a block every few elements.
#include <cstddef>
#include <utility>
#include <vector>

namespace pr {

template <class T>
class RingBuffer {
 public:
  bool empty() const { return size_ == 0; }
  std::size_t size() const { return size_; }
  T& operator[](std::size_t i) { return data_[(head_ + i) & mask_]; }
  const T& operator[](std::size_t i) const { return data_[(head_ + i) & mask_]; }
  T& front() { return (*this)[0]; }
  const T& front() const { return (*this)[0]; }
  T& back() { return (*this)[size_ - 1]; }
  const T& back() const { return (*this)[size_ - 1]; }

  void push_back(T v) {
    if (size_ == data_.size()) grow();
    data_[(head_ + size_) & mask_] = std::move(v);
    ++size_;
  }
  void pop_front() {
    head_ = (head_ + 1) & mask_;
    --size_;
  }
  void clear() { head_ = size_ = 0; }

  /// Index of the first element not less than `key` by `less(element, key)` (binary search).
  template <class K, class Less>
  std::size_t lower_bound(const K& key, Less less) const {
    std::size_t lo = 0, hi = size_;
    while (lo < hi) {
      std::size_t mid = (lo + hi) / 2;
      if (less((*this)[mid], key)) lo = mid + 1;
      else hi = mid;
    }
    return lo;
  }

 private:
  void grow() {
    std::vector<T> bigger(data_.empty() ? 16 : data_.size() * 2);
    for (std::size_t i = 0; i < size_; ++i) bigger[i] = std::move((*this)[i]);
    data_ = std::move(bigger);
    head_ = 0;
    mask_ = data_.size() - 1;
  }

  std::vector<T> data_;
  std::size_t head_ = 0, size_ = 0, mask_ = 0;
};

}  // namespace pr
