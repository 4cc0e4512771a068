#include "framework/train/inference_timing.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

#include "framework/core/compute_threads.h"

namespace marl {
namespace {

// Forwards every call to the learner it wraps and records the wall time of each act() in
// microseconds: the batch-1 inference latency of Table VIII. The clock reads enclose act()
// alone. (A virtual added to Learner must be forwarded here too.)
class ActTimer final : public Learner {
 public:
  explicit ActTimer(std::unique_ptr<Learner> inner) : inner_(std::move(inner)) {}
  void act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) override {
    const auto start = std::chrono::steady_clock::now();
    inner_->act(view, mode, rng, actions);
    latencies_us_.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count());
  }
  void attach(const MultiAgentEnv& env) override { inner_->attach(env); }
  void observe(const TransitionView& transition) override { inner_->observe(transition); }
  int updates_due() override { return inner_->updates_due(); }
  Stats update() override { return inner_->update(); }
  Stats end_episode() override { return inner_->end_episode(); }
  Stats diagnostics() const override { return inner_->diagnostics(); }
  void save(BinaryWriter& out) const override { inner_->save(out); }
  void load(BinaryReader& in) override { inner_->load(in); }
  InferenceCost inference_cost() const override { return inner_->inference_cost(); }

  std::unique_ptr<Learner> release() { return std::move(inner_); }
  const std::vector<double>& latencies_us() const { return latencies_us_; }

 private:
  std::unique_ptr<Learner> inner_;
  std::vector<double> latencies_us_;
};

// The q-quantile of `values` (linear interpolation between the order statistics); NaN if empty.
double quantile(std::vector<double> values, double q) {
  if (values.empty()) return NAN;
  std::sort(values.begin(), values.end());
  const double position = q * static_cast<double>(values.size() - 1);
  const auto below = static_cast<std::size_t>(std::floor(position));
  const std::size_t above = std::min(below + 1, values.size() - 1);
  return values[below] + (position - static_cast<double>(below)) * (values[above] - values[below]);
}

nlohmann::json finite_or_null(double value) { return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json(nullptr); }

}  // namespace

void InferenceTiming::begin(std::unique_ptr<Learner>& learner) { learner = std::make_unique<ActTimer>(std::move(learner)); }

void InferenceTiming::end(std::unique_ptr<Learner>& learner, bool record) {
  auto& timer = static_cast<ActTimer&>(*learner);
  if (record) {
    latency_ = nlohmann::json::object();
    latency_["latency_us_median"] = finite_or_null(quantile(timer.latencies_us(), 0.5));
    latency_["latency_us_p90"] = finite_or_null(quantile(timer.latencies_us(), 0.9));
    latency_["acts_timed"] = timer.latencies_us().size();
    latency_["threads"] = compute_threads();
  }
  learner = timer.release();  // destroys the timer
}

nlohmann::json InferenceTiming::block(const Learner& learner) const {
  const InferenceCost cost = learner.inference_cost();
  nlohmann::json block;
  block["flops_per_step"] = cost.flops_per_step;
  block["parameters"] = cost.parameters;
  block["networks"] = cost.networks;
  const bool measured = latency_.is_object();
  for (const char* key : {"latency_us_median", "latency_us_p90", "acts_timed"})
    block[key] = measured ? latency_.at(key) : nlohmann::json(nullptr);
  block["threads"] = measured ? latency_.at("threads") : nlohmann::json(compute_threads());
  return block;
}

}  // namespace marl
