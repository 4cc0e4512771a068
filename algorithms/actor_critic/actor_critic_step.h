#pragma once
// The actor-critic kit's step (iac, ppo, maddpg): host buffers as tensors, per-member gradient
// norms and clipping of a BatchedMlp (each agent's network clipped by its own norm, as M separate
// networks would be), one optimiser step of an actor and a critic, acting from masked-softmax
// logits, and the numerical guards' helpers. A torch header: torch translation units only.

#include <torch/torch.h>

#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "framework/core/error.h"
#include "framework/core/learner.h"
#include "framework/core/rng.h"
#include "framework/nn/agent_network.h"
#include "framework/nn/torch_modules.h"

namespace marl::algorithms::ac {

// Table VIII: what acts at execution time is the actor (one member per agent); the critic is
// training-only and not counted.
inline InferenceCost actor_inference_cost(const nn::AgentNetwork& actor, int num_agents) {
  return nn::agent_network_cost(actor, num_agents, "actor");
}

// The actor `marl export` writes (the MLP; none for an entity network).
inline std::optional<ExportedNetwork> export_actor(const nn::AgentNetwork& actor, bool shared) {
  return nn::export_agent_network(actor, "actor", shared);
}

// A host buffer as a tensor on `device` (copied).
using nn::to_tensor;

// [members]: the L2 norm of each member's gradient over all of the network's parameters (every
// parameter is [members, in, out], as in BatchedMlp and the entity network's layers).
inline torch::Tensor member_gradient_norms(const torch::nn::Module& net, int members) {
  torch::NoGradGuard no_grad;
  torch::Tensor squared;
  for (const auto& parameter : net.parameters()) {
    if (!parameter.grad().defined()) continue;
    const torch::Tensor s = parameter.grad().pow(2).sum({1, 2});  // [members, in, out]
    squared = squared.defined() ? squared + s : s;
  }
  if (!squared.defined()) return torch::zeros({members});
  return squared.sqrt();
}
inline torch::Tensor member_gradient_norms(const nn::BatchedMlp& net) { return member_gradient_norms(*net, net->members()); }
inline torch::Tensor member_gradient_norms(const nn::AgentNetwork& net) { return member_gradient_norms(*net, net.members()); }

// Scales member m's gradient by min(1, max_norm / norm_m).
inline void clip_member_gradients(torch::nn::Module& net, int members, const torch::Tensor& norms, double max_norm) {
  torch::NoGradGuard no_grad;
  const torch::Tensor scale = (max_norm / (norms + 1e-6)).clamp_max(1.0).view({members, 1, 1});
  for (auto& parameter : net.parameters())
    if (parameter.grad().defined()) parameter.mutable_grad().mul_(scale);
}
inline void clip_member_gradients(nn::BatchedMlp& net, const torch::Tensor& norms, double max_norm) {
  clip_member_gradients(*net, net->members(), norms, max_norm);
}
inline void clip_member_gradients(nn::AgentNetwork& net, const torch::Tensor& norms, double max_norm) {
  clip_member_gradients(*net, net.members(), norms, max_norm);
}

// Numerical guard of act(): throws NumericalError naming the agent when a policy logit on the
// host is not finite (a NaN would silently pick an arbitrary action). A host loop over
// agents * actions values, no tensor operation.
inline void check_finite_logits(const float* logits, int agents, int num_actions, const StepView& view, ActMode mode,
                                std::int64_t steps_done) {
  for (int agent = 0; agent < agents; ++agent)
    for (int a = 0; a < num_actions; ++a) {
      const float value = logits[static_cast<std::size_t>(agent) * num_actions + a];
      if (std::isfinite(value)) continue;
      NumericalFault fault;
      fault.quantity = "policy_logit";
      fault.where = mode == ActMode::Greedy ? "greedy act" : "act";
      fault.agent = agent;
      if (mode == ActMode::Explore) fault.total_step = steps_done + 1;
      fault.episode_step = view.step + 1;
      fault.values[std::string("logit[").append(std::to_string(a)).append("]")] = value;
      throw NumericalError(fault);
    }
}

// A numerical fault of an update: which quantity, whose (agent), and the scalars seen.
inline NumericalFault update_fault(std::int64_t update, std::int64_t total_step) {
  NumericalFault fault;
  fault.where = "update";
  fault.update = update;
  fault.total_step = total_step;
  return fault;
}

// Sets fault.quantity and fault.agent to the first of `candidates` (name, [agents, ...] tensor)
// holding a non-finite value; returns whether one did.
inline bool attribute_fault(NumericalFault& fault,
                            std::initializer_list<std::pair<const char*, const torch::Tensor*>> candidates) {
  for (const auto& [name, values] : candidates) {
    const std::int64_t agent = nn::first_non_finite_row(*values);
    if (agent < 0) continue;
    fault.quantity = name;
    fault.agent = static_cast<int>(agent);
    fault.values[std::string(name) + "_abs_max"] = nn::row_abs_max(*values, agent);
    return true;
  }
  return false;
}

// What one actor-and-critic step saw: the losses (summed over agents) and the mean of the
// members' gradient norms, before clipping.
struct ActorCriticStepScalars {
  double actor_loss = 0, critic_loss = 0, actor_grad_norm = 0, critic_grad_norm = 0;
};

// One optimiser step of an actor and a critic on their losses (each a sum over agents of
// per-agent means): both backward passes, each member's gradient norm, the numerical guard
// before anything steps, per-member clipping to `grad_clip_norm` (0: none), both Adam steps.
// On a non-finite loss or norm it throws the NumericalError of update `update` after
// `total_step` steps, with the per-agent means of the scalars and the quantity and agent that
// `attribute(fault, actor_norms, critic_norms)` names (it returns false when it finds none:
// "loss"). `attribute` runs only then, so it may compute what the healthy path never needs.
template <typename Attribute>
ActorCriticStepScalars step_actor_and_critic(nn::AgentNetwork& actor, nn::BatchedMlp& critic,
                                             torch::optim::Optimizer& actor_optimizer,
                                             torch::optim::Optimizer& critic_optimizer, const torch::Tensor& actor_loss,
                                             const torch::Tensor& critic_loss, int agents, double grad_clip_norm,
                                             std::int64_t update, std::int64_t total_step, Attribute&& attribute) {
  actor_optimizer.zero_grad();
  critic_optimizer.zero_grad();
  actor_loss.backward();
  critic_loss.backward();
  const torch::Tensor actor_norms = member_gradient_norms(actor);
  const torch::Tensor critic_norms = member_gradient_norms(critic);
  // The losses carry every value, logit and return of the batch; the norms are those clipping uses.
  ActorCriticStepScalars scalars;
  scalars.actor_loss = actor_loss.item<double>();
  scalars.critic_loss = critic_loss.item<double>();
  scalars.actor_grad_norm = actor_norms.mean().item<double>();
  scalars.critic_grad_norm = critic_norms.mean().item<double>();
  if (!std::isfinite(scalars.actor_loss) || !std::isfinite(scalars.critic_loss) ||
      !std::isfinite(scalars.actor_grad_norm) || !std::isfinite(scalars.critic_grad_norm)) {
    NumericalFault fault = update_fault(update, total_step);
    fault.values = {{"actor_loss", scalars.actor_loss / agents}, {"critic_loss", scalars.critic_loss / agents},
                    {"actor_grad_norm", scalars.actor_grad_norm}, {"critic_grad_norm", scalars.critic_grad_norm}};
    if (!attribute(fault, actor_norms, critic_norms)) fault.quantity = "loss";
    throw NumericalError(fault);
  }
  if (grad_clip_norm > 0) {
    clip_member_gradients(actor, actor_norms, grad_clip_norm);
    clip_member_gradients(critic, critic_norms, grad_clip_norm);
  }
  actor_optimizer.step();
  critic_optimizer.step();
  return scalars;
}

// Draws an index from `probabilities[0..n)` (illegal entries are 0) with one uniform draw; the
// last legal entry absorbs rounding. Throws when no entry is legal.
inline int sample_legal(const float* probabilities, const std::uint8_t* mask, int n, Rng& rng) {
  const double u = rng.uniform();
  double cumulative = 0;
  int last = -1;
  for (int a = 0; a < n; ++a) {
    if (!mask[a]) continue;
    last = a;
    cumulative += probabilities[a];
    if (u < cumulative) return a;
  }
  if (last < 0) throw Error("actor-critic: an agent has no legal action");
  return last;
}

// The joint action of masked-softmax actors from their logits [agents, 1, A] and the view's
// masks [agents, 1, A] (on the logits' device): the legal argmax when greedy, else one draw
// per agent from the masked softmax. Non-finite logits throw first (check_finite_logits).
inline void act_from_logits(const torch::Tensor& logits, const torch::Tensor& masks, const StepView& view, ActMode mode,
                            std::int64_t steps_done, Rng& rng, std::span<int> actions) {
  const int agents = static_cast<int>(logits.size(0)), num_actions = static_cast<int>(logits.size(2));
  {
    const torch::Tensor host_logits = logits.to(torch::kCPU).contiguous();
    check_finite_logits(host_logits.data_ptr<float>(), agents, num_actions, view, mode, steps_done);
  }
  if (mode == ActMode::Greedy) {
    const torch::Tensor best = nn::masked_argmax(logits, masks).to(torch::kCPU).contiguous();
    for (int agent = 0; agent < agents; ++agent) actions[agent] = static_cast<int>(best.data_ptr<std::int64_t>()[agent]);
    return;
  }
  const torch::Tensor probabilities = nn::masked_softmax(logits, masks).to(torch::kCPU).contiguous();
  for (int agent = 0; agent < agents; ++agent)
    actions[agent] = sample_legal(probabilities.data_ptr<float>() + static_cast<std::size_t>(agent) * num_actions,
                                  view.mask(agent).data(), num_actions, rng);
}

}  // namespace marl::algorithms::ac
