#pragma once
// The cost of acting, for summary.json "inference" (the paper's Table VIII): the acting
// networks' FLOPs and parameters (Learner::inference_cost) and, once the final evaluation ran
// with every act() timed, the median and 90th-percentile batch-1 latency.

#include <memory>

#include <nlohmann/json.hpp>

#include "framework/core/learner.h"

namespace marl {

class InferenceTiming {
 public:
  // Runs `evaluation` with every act() of `learner` timed (the learner is wrapped for the
  // duration and handed back, also when the evaluation throws).
  template <typename Evaluation>
  void measure(std::unique_ptr<Learner>& learner, Evaluation&& evaluation) {
    begin(learner);
    try {
      evaluation();
    } catch (...) {
      end(learner, /*record=*/false);
      throw;
    }
    end(learner, /*record=*/true);
  }

  // summary.json "inference": the learner's cost and the latencies (null before measure()).
  nlohmann::json block(const Learner& learner) const;

  // The latencies as checkpoints keep them (JSON; null before measure()).
  const nlohmann::json& latency() const { return latency_; }
  void restore(nlohmann::json latency) { latency_ = std::move(latency); }

 private:
  void begin(std::unique_ptr<Learner>& learner);
  void end(std::unique_ptr<Learner>& learner, bool record);
  nlohmann::json latency_;  // null until measured
};

}  // namespace marl
