#pragma once
// Progress of a training run on stderr: a redrawn bar on a terminal, or a line every few
// seconds in logs, with episodes per second and the estimated time left.

#include <chrono>
#include <cstdint>
#include <string>

namespace marl {

class ProgressDisplay {
 public:
  // mode: "auto" (bar on a terminal, lines otherwise), "bar", "lines", "none".
  ProgressDisplay(std::string label, std::int64_t total, std::int64_t start, std::string mode, double interval_s);
  // `detail` is appended to the line (latest return, evaluation score).
  void update(std::int64_t done, const std::string& detail, bool force = false);
  void finish(const std::string& detail);

  static std::string format_duration(double seconds);  // "1:02:03" or "2:03"

 private:
  std::string line(std::int64_t done, const std::string& detail) const;

  std::string label_;
  std::int64_t total_, start_;
  bool bar_ = false, enabled_ = true;
  double interval_s_;
  std::chrono::steady_clock::time_point begin_, last_;
};

}  // namespace marl
