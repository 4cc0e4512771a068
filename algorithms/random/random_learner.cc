// The `random` learner: a uniformly random legal action for every agent. It is the reference
// every learning curve is compared against, and the simplest example of a Learner.

#include <vector>

#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"

namespace marl::algorithms {
namespace {

class RandomLearner final : public Learner {
 public:
  explicit RandomLearner(const EnvSpec& spec) : spec_(spec) {}

  void act(const StepView& view, ActMode, Rng& rng, std::span<int> actions) override {
    for (int agent = 0; agent < spec_.num_agents; ++agent) {
      const auto mask = view.mask(agent);
      legal_.clear();
      for (int a = 0; a < spec_.num_actions; ++a)
        if (mask[a]) legal_.push_back(a);
      if (legal_.empty())
        throw Error(spec_.name + ": agent " + std::to_string(agent) + " has no legal action at step " +
                    std::to_string(view.step));
      actions[agent] = legal_[rng.uniform_int(legal_.size())];
    }
  }
  void save(BinaryWriter& out) const override { out.write_tag("random"); }
  void load(BinaryReader& in) override { in.expect_tag("random"); }

 private:
  EnvSpec spec_;
  std::vector<int> legal_;
};

AlgorithmInfo random_info() {
  AlgorithmInfo info;
  info.name = "random";
  info.description = "uniformly random legal actions (the baseline every learner must beat)";
  info.make = [](const EnvSpec& spec, const config::Params&, const LearnerContext&) {
    return std::make_unique<RandomLearner>(spec);
  };
  return info;
}

}  // namespace

MARL_REGISTER_ALGORITHM(random_info);

}  // namespace marl::algorithms
