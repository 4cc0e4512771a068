#pragma once
// Scalar schedules over training time (exploration rate, PER's beta, temperatures):
//   linear:       value(t) = start + (end - start) * min(1, t / duration)   (duration > 0)
//   linear_rate:  value(t) = start - rate * t, clamped at end              (the paper's epsilon rule)
//   exponential:  value(t) = start * rate^t, clamped at end
// `t` counts episodes or environment steps; which one is the caller's choice.

#include <algorithm>
#include <cmath>
#include <string>

namespace marl {

struct Schedule {
  enum class Kind { Linear, LinearRate, Exponential } kind = Kind::Linear;
  double start = 1.0;
  double end = 0.0;
  double duration = 1.0;  // Linear
  double rate = 0.0;      // LinearRate (decrement per unit) and Exponential (factor per unit)

  double value(double t) const {
    switch (kind) {
      case Kind::Linear:
        return start + (end - start) * std::clamp(t / std::max(duration, 1e-12), 0.0, 1.0);
      case Kind::LinearRate:
        return start >= end ? std::max(end, start - rate * t) : std::min(end, start + rate * t);
      case Kind::Exponential:
        return start >= end ? std::max(end, start * std::pow(rate, t)) : std::min(end, start * std::pow(rate, t));
    }
    return start;
  }
};

}  // namespace marl
