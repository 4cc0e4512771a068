#include "framework/train/progress.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fmt/format.h>

namespace marl {

ProgressDisplay::ProgressDisplay(std::string label, std::int64_t total, std::int64_t start, std::string mode,
                                 double interval_s)
    : label_(std::move(label)), total_(total), start_(start), interval_s_(interval_s) {
  if (mode == "none") enabled_ = false;
  bar_ = mode == "bar" || (mode == "auto" && ::isatty(STDERR_FILENO));
  if (bar_) interval_s_ = 0.2;
  begin_ = last_ = std::chrono::steady_clock::now();
}

std::string ProgressDisplay::format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const auto total = static_cast<long long>(seconds + 0.5);
  if (total >= 3600) return fmt::format("{}:{:02}:{:02}", total / 3600, (total / 60) % 60, total % 60);
  return fmt::format("{}:{:02}", total / 60, total % 60);
}

std::string ProgressDisplay::line(std::int64_t done, const std::string& detail) const {
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin_).count();
  const double rate = elapsed > 0 ? static_cast<double>(done - start_) / elapsed : 0.0;
  const double eta = rate > 0 ? static_cast<double>(total_ - done) / rate : NAN;
  const double percent = total_ > 0 ? 100.0 * static_cast<double>(done) / static_cast<double>(total_) : 100.0;
  std::string text = fmt::format("[{}] episode {}/{} {:5.1f}% | {:.1f} ep/s | elapsed {} | ETA {}", label_, done,
                                 total_, percent, rate, format_duration(elapsed), format_duration(eta));
  if (!detail.empty()) text += " | " + detail;
  return text;
}

void ProgressDisplay::update(std::int64_t done, const std::string& detail, bool force) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (!force && std::chrono::duration<double>(now - last_).count() < interval_s_) return;
  last_ = now;
  if (bar_) std::fprintf(stderr, "\r\033[K%s", line(done, detail).c_str());
  else std::fprintf(stderr, "%s\n", line(done, detail).c_str());
  std::fflush(stderr);
}

void ProgressDisplay::finish(const std::string& detail) {
  if (!enabled_) return;
  if (bar_) std::fprintf(stderr, "\r\033[K%s\n", line(total_, detail).c_str());
  else std::fprintf(stderr, "%s\n", line(total_, detail).c_str());
  std::fflush(stderr);
}

}  // namespace marl
