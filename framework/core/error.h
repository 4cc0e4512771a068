#pragma once
// The one exception type users see. Its message is complete on its own (which file, key, line
// or slot, and what is allowed), so the CLI prints it as it is and exits non-zero.

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>

namespace marl {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

// An action the environment's mask forbids, or an index outside the action space.
class IllegalActionError : public Error {
 public:
  using Error::Error;
};

// What a numerical guard saw when a loss, a Q-value, a policy output, a gradient or a training
// transition was not finite (NaN or infinite). Learners fill what they know (quantity, agent,
// update, total_step, values); the trainer adds the episode and the step within it.
struct NumericalFault {
  std::string quantity;          // "loss", "q_value", "bootstrap_target", "gradient_norm", "reward", ...
  std::string where;             // "update", "act" or "observe"
  int agent = -1;                // the agent it belongs to; -1: not attributable (a shared network)
  std::int64_t total_step = -1;  // training environment steps, counting the one in progress (1-based)
  std::int64_t update = -1;      // 1-based index of the gradient update that faulted; -1: not in an update
  std::int64_t episode = -1;     // 1-based training episode (train.csv's "episode")
  std::int64_t episode_step = -1;  // 1-based step within that episode
  std::map<std::string, double> values;  // what was seen (loss, grad norm, largest |Q|, ...)
  std::string during;            // where outside training, e.g. "during the evaluation after training episode 4"
  // In a round of episodes played side by side (Learner::parallel_envs): the environment copy
  // whose step faulted; -1 otherwise (one episode at a time, or the update after a round).
  int stream = -1;
};

// "non-finite critic_loss for agent 1 at update 12 (step 37, episode 7, step 2 of the
// episode); seen: critic_grad_norm=nan, critic_loss=inf".
inline std::string describe_numerical_fault(const NumericalFault& fault) {
  // Built with append: `"literal" + std::string&&` trips g++ 12's -Wrestrict false positive.
  const auto number = [](double value) {
    if (std::isnan(value)) return std::string("nan");  // printf may write "-nan"
    char text[32];
    std::snprintf(text, sizeof text, "%.6g", value);  // inf, -inf as such
    return std::string(text);
  };
  std::string message = "non-finite ";
  message.append(fault.quantity);
  if (fault.agent >= 0) message.append(" for agent ").append(std::to_string(fault.agent));
  else message.append(" (not attributable to one agent)");
  if (fault.where == "update" && fault.update >= 0) message.append(" at update ").append(std::to_string(fault.update));
  else if (!fault.where.empty()) message.append(" in ").append(fault.where);
  std::string context;
  const auto add = [&](const char* label, std::int64_t value, const char* suffix) {
    if (value < 0) return;
    if (!context.empty()) context.append(", ");
    context.append(label).append(std::to_string(value)).append(suffix);
  };
  add("step ", fault.total_step, "");
  add("episode ", fault.episode, "");
  add("step ", fault.episode_step, " of the episode");
  if (!context.empty()) message.append(" (").append(context).append(")");
  if (!fault.during.empty()) message.append(" ").append(fault.during);
  const char* separator = "; seen: ";
  for (const auto& [name, value] : fault.values) {
    message.append(separator).append(name).append("=").append(number(value));
    separator = ", ";
  }
  return message;
}

// A numerical guard fired: training cannot go on from this state. Carries the fault so that
// the trainer can complete it and write <run>/failure.json.
class NumericalError : public Error {
 public:
  explicit NumericalError(NumericalFault fault, const std::string& suffix = "")
      : Error(describe_numerical_fault(fault) + suffix), fault_(std::move(fault)) {}
  const NumericalFault& fault() const { return fault_; }

 private:
  NumericalFault fault_;
};

}  // namespace marl
