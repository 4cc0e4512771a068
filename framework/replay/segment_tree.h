#pragma once
// Array-backed segment trees over a fixed number of leaves, for prioritised replay: a sum tree
// (total and prefix-sum search, to sample proportionally to priority) and a min tree (the
// smallest priority, for the largest importance weight). The leaf count is rounded up to a
// power of two; the padding leaves hold the operation's identity (0 for sum, +inf for min) so
// they never contribute. Node 1 is the root, node k has children 2k and 2k+1, and leaf i is
// node leaves + i. Every update recomputes the path to the root from the children (O(log n)),
// instead of adding deltas, so rounding errors never accumulate over millions of updates.

#include <cstddef>
#include <limits>
#include <vector>

namespace marl {

class SumTree {
 public:
  explicit SumTree(std::size_t capacity);

  // Sets leaf `leaf` (< capacity) to `value` (finite, >= 0).
  void set(std::size_t leaf, double value);
  double get(std::size_t leaf) const { return nodes_[leaves_ + leaf]; }
  double total() const { return nodes_[1]; }
  // The leaf whose cumulative range [sum of leaves before it, that plus its value) contains
  // `prefix_sum`. Values outside [0, total()) are clamped, so the result is always a leaf with
  // a positive value as long as total() > 0. Leaves with value 0 are never returned then.
  std::size_t find_prefix_sum(double prefix_sum) const;
  // Sets every leaf to 0.
  void clear();

  std::size_t capacity() const { return capacity_; }

 private:
  std::size_t capacity_;
  std::size_t leaves_;         // capacity rounded up to a power of two
  std::vector<double> nodes_;  // 2 * leaves_, nodes_[0] unused
};

class MinTree {
 public:
  explicit MinTree(std::size_t capacity);

  // Sets leaf `leaf` (< capacity) to `value`.
  void set(std::size_t leaf, double value);
  double get(std::size_t leaf) const { return nodes_[leaves_ + leaf]; }
  // Smallest leaf value; +inf while no leaf has been set.
  double min() const { return nodes_[1]; }
  // Sets every leaf back to +inf.
  void clear();

  std::size_t capacity() const { return capacity_; }

  static constexpr double kEmpty = std::numeric_limits<double>::infinity();

 private:
  std::size_t capacity_;
  std::size_t leaves_;
  std::vector<double> nodes_;
};

}  // namespace marl
