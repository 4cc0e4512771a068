#include "framework/replay/segment_tree.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <string>

#include "framework/core/error.h"

namespace marl {
namespace {

std::size_t leaf_count(std::size_t capacity, const char* tree) {
  if (capacity == 0) throw Error(std::string(tree) + ": capacity must be > 0");
  return std::bit_ceil(capacity);
}

void check_leaf(std::size_t leaf, std::size_t capacity, const char* tree) {
  if (leaf >= capacity)
    throw Error(std::string(tree) + ": leaf " + std::to_string(leaf) + " is outside capacity " +
                std::to_string(capacity));
}

}  // namespace

SumTree::SumTree(std::size_t capacity)
    : capacity_(capacity), leaves_(leaf_count(capacity, "SumTree")), nodes_(2 * leaves_, 0.0) {}

void SumTree::set(std::size_t leaf, double value) {
  check_leaf(leaf, capacity_, "SumTree");
  if (!(value >= 0.0) || !std::isfinite(value))
    throw Error("SumTree: leaf value must be finite and >= 0, got " + std::to_string(value));
  std::size_t node = leaves_ + leaf;
  nodes_[node] = value;
  for (node /= 2; node >= 1; node /= 2) nodes_[node] = nodes_[2 * node] + nodes_[2 * node + 1];
}

std::size_t SumTree::find_prefix_sum(double prefix_sum) const {
  prefix_sum = std::max(prefix_sum, 0.0);
  std::size_t node = 1;
  while (node < leaves_) {
    const double left = nodes_[2 * node];
    const double right = nodes_[2 * node + 1];
    // Go right only when the remaining mass lies there and the right subtree has mass: a prefix
    // sum at or beyond total() (rounding, or a caller's u == total) then ends at the last
    // positive leaf instead of a zero-valued one.
    if (prefix_sum >= left && right > 0.0) {
      prefix_sum -= left;
      node = 2 * node + 1;
    } else {
      node = 2 * node;
    }
  }
  return node - leaves_;
}

void SumTree::clear() { std::fill(nodes_.begin(), nodes_.end(), 0.0); }

MinTree::MinTree(std::size_t capacity)
    : capacity_(capacity), leaves_(leaf_count(capacity, "MinTree")), nodes_(2 * leaves_, kEmpty) {}

void MinTree::set(std::size_t leaf, double value) {
  check_leaf(leaf, capacity_, "MinTree");
  if (std::isnan(value)) throw Error("MinTree: leaf value must not be NaN");
  std::size_t node = leaves_ + leaf;
  nodes_[node] = value;
  for (node /= 2; node >= 1; node /= 2) nodes_[node] = std::min(nodes_[2 * node], nodes_[2 * node + 1]);
}

void MinTree::clear() { std::fill(nodes_.begin(), nodes_.end(), kEmpty); }

}  // namespace marl
