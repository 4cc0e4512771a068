#include "algorithms/iac/iac_learner.h"

#include <fmt/format.h>

#include <cmath>

#include "algorithms/actor_critic/actor_critic_step.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"

namespace marl::algorithms {

std::vector<float> segment_returns(const std::vector<float>& rewards, const std::vector<float>& next_values,
                                   const std::vector<std::uint8_t>& terminated, double gamma, int n_steps) {
  const std::size_t length = rewards.size();
  const std::size_t n = n_steps <= 0 ? length : static_cast<std::size_t>(n_steps);
  std::vector<float> returns(length, 0.0f);
  for (std::size_t t = 0; t < length; ++t) {
    double sum = 0, discount = 1;
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t j = t + k;
      sum += discount * rewards[j];
      discount *= gamma;
      if (terminated[j]) break;
      if (j + 1 == length || k + 1 == n) {
        sum += discount * next_values[j];
        break;
      }
    }
    returns[t] = static_cast<float>(sum);
  }
  return returns;
}

IacLearner::IacLearner(const EnvSpec& spec, IacConfig config, const LearnerContext& context)
    : spec_(spec),
      config_(std::move(config)),
      device_(nn::resolve_device(config_.device)),
      networks_(ac::make_actor_critic(config_, spec_,
                                      {.members = spec_.num_agents,
                                       .actor_input_dim = spec_.obs_dim,
                                       .num_actions = spec_.num_actions,
                                       .critic_input_dim = spec_.obs_dim},
                                      context.seed, device_)) {}

torch::Tensor IacLearner::policy(const torch::Tensor& observations, const torch::Tensor& masks) {
  return nn::masked_softmax(networks_.actor.forward(observations), masks);
}

void IacLearner::act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) {
  const int agents = spec_.num_agents, num_actions = spec_.num_actions;
  torch::NoGradGuard no_grad;
  const auto observations =
      torch::from_blob(const_cast<float*>(view.observations.data()), {agents, 1, spec_.obs_dim}).to(device_);
  const auto masks =
      torch::from_blob(const_cast<std::uint8_t*>(view.action_masks.data()), {agents, 1, num_actions}, torch::kUInt8)
          .to(device_);
  const torch::Tensor logits = networks_.actor.forward(observations);
  ac::act_from_logits(logits, masks, view, mode, steps_, rng, actions);
}

void IacLearner::observe(const TransitionView& t) {
  check_transition_finite(t, steps_ + 1);
  observations_.insert(observations_.end(), t.observations.begin(), t.observations.end());
  next_observations_.insert(next_observations_.end(), t.next_observations.begin(), t.next_observations.end());
  masks_.insert(masks_.end(), t.masks.begin(), t.masks.end());
  actions_.insert(actions_.end(), t.actions.begin(), t.actions.end());
  rewards_.insert(rewards_.end(), t.rewards.begin(), t.rewards.end());
  terminated_.push_back(t.terminated ? 1 : 0);
  ++steps_;
}

int IacLearner::updates_due() {
  return config_.update_every > 0 && segment_length() >= static_cast<std::size_t>(config_.update_every) ? 1 : 0;
}

Stats IacLearner::update() { return segment_length() > 0 ? update_segment() : Stats{}; }

Stats IacLearner::update_segment() {
  const int agents = spec_.num_agents, num_actions = spec_.num_actions;
  const auto length = static_cast<std::int64_t>(segment_length());
  // Agent-major [N, T, ...] tensors, as the batched networks take them.
  const torch::Tensor observations =
      ac::to_tensor(observations_, {length, agents, spec_.obs_dim}, torch::kFloat, device_).transpose(0, 1).contiguous();
  const torch::Tensor next_observations =
      ac::to_tensor(next_observations_, {length, agents, spec_.obs_dim}, torch::kFloat, device_)
          .transpose(0, 1)
          .contiguous();
  const torch::Tensor masks =
      ac::to_tensor(masks_, {length, agents, num_actions}, torch::kUInt8, device_).transpose(0, 1).contiguous();
  const torch::Tensor actions =
      ac::to_tensor(actions_, {length, agents}, torch::kInt, device_).transpose(0, 1).to(torch::kLong).contiguous();

  torch::Tensor next_values;
  {
    torch::NoGradGuard no_grad;
    next_values = networks_.critic->forward(next_observations).squeeze(-1).to(torch::kCPU).contiguous();  // [N, T]
  }
  std::vector<float> returns_host(static_cast<std::size_t>(agents * length));
  std::vector<float> rewards(length), next(length);
  for (int agent = 0; agent < agents; ++agent) {
    for (std::int64_t t = 0; t < length; ++t) {
      rewards[t] = rewards_[static_cast<std::size_t>(t * agents + agent)];
      next[t] = next_values.data_ptr<float>()[agent * length + t];
    }
    const auto g = segment_returns(rewards, next, terminated_, config_.gamma,
                                   config_.returns == ReturnKind::NStep ? config_.n_steps : 0);
    std::copy(g.begin(), g.end(), returns_host.begin() + agent * length);
  }
  const torch::Tensor returns = ac::to_tensor(returns_host, {agents, length}, torch::kFloat, device_);

  const torch::Tensor values = networks_.critic->forward(observations).squeeze(-1);  // [N, T]
  const torch::Tensor logits = networks_.actor.forward(observations);              // [N, T, A]
  torch::Tensor advantages = (returns - values).detach();
  if (config_.normalize_advantage && length > 1)
    advantages = (advantages - advantages.mean(1, true)) / (advantages.std(1, true, true) + 1e-8);
  const torch::Tensor log_probabilities =
      nn::masked_log_softmax(logits, masks).gather(2, actions.unsqueeze(-1)).squeeze(-1);  // [N, T]
  const torch::Tensor entropy = nn::masked_entropy(logits, masks);                       // [N, T]
  // Sums over agents of per-agent means: each agent's gradient is what its own networks alone get.
  const torch::Tensor actor_loss =
      -(advantages * log_probabilities).mean(1).sum() - config_.entropy_coef * entropy.mean(1).sum();
  const torch::Tensor critic_loss = config_.value_coef * (returns - values).pow(2).mean(1).sum();

  const ac::ActorCriticStepScalars step = ac::step_actor_and_critic(
      networks_.actor, networks_.critic, *networks_.actor_optimizer, *networks_.critic_optimizer, actor_loss, critic_loss, agents, config_.grad_clip_norm,
      updates_ + 1, steps_, [&](NumericalFault& fault, const torch::Tensor& actor_norms, const torch::Tensor& critic_norms) {
        // Per-agent losses, computed only now, to say whose they are.
        const torch::Tensor agent_actor_losses =
            -(advantages * log_probabilities).mean(1) - config_.entropy_coef * entropy.mean(1);
        const torch::Tensor agent_critic_losses = config_.value_coef * (returns - values).pow(2).mean(1);
        // The most specific cause first: the return (a reward or the bootstrap value), the
        // critic's value, the actor's logits, the losses, then the gradients.
        return ac::attribute_fault(fault, {{"return", &returns},
                                           {"value", &values},
                                           {"policy_logit", &logits},
                                           {"actor_loss", &agent_actor_losses},
                                           {"critic_loss", &agent_critic_losses},
                                           {"actor_gradient_norm", &actor_norms},
                                           {"critic_gradient_norm", &critic_norms}});
      });
  const double actor_loss_value = step.actor_loss, critic_loss_value = step.critic_loss;
  const double actor_norm_mean = step.actor_grad_norm, critic_norm_mean = step.critic_grad_norm;
  ++updates_;
  last_entropy_ = entropy.detach().mean().item<double>();

  observations_.clear();
  next_observations_.clear();
  masks_.clear();
  actions_.clear();
  rewards_.clear();
  terminated_.clear();
  return {{"actor_loss", actor_loss_value / agents},
          {"critic_loss", critic_loss_value / agents},
          {"entropy", last_entropy_},
          {"value_mean", values.detach().mean().item<double>()},
          {"return_estimate_mean", returns.mean().item<double>()},
          {"actor_grad_norm", actor_norm_mean},
          {"critic_grad_norm", critic_norm_mean}};
}

InferenceCost IacLearner::inference_cost() const { return ac::actor_inference_cost(networks_.actor, spec_.num_agents); }

Stats IacLearner::end_episode() {
  ++episodes_;
  return segment_length() > 0 ? update_segment() : Stats{};
}

Stats IacLearner::diagnostics() const {
  return {{"policy_entropy", last_entropy_}, {"updates", static_cast<double>(updates_)}};
}

void IacLearner::save(BinaryWriter& out) const {
  out.write_tag("iac");
  out.write<std::int32_t>(spec_.num_agents);
  out.write<std::int32_t>(spec_.obs_dim);
  out.write<std::int32_t>(spec_.num_actions);
  out.write_vector(config_.actor_hidden);
  out.write_vector(config_.critic_hidden);
  out.write<std::int64_t>(steps_);
  out.write<std::int64_t>(episodes_);
  out.write<std::int64_t>(updates_);
  out.write<double>(last_entropy_);
  out.write_vector(nn::save_module_bytes(*networks_.actor));
  out.write_vector(nn::save_module_bytes(*networks_.critic));
  out.write_vector(nn::save_optimizer_bytes(*networks_.actor_optimizer));
  out.write_vector(nn::save_optimizer_bytes(*networks_.critic_optimizer));
  out.write_vector(observations_);
  out.write_vector(next_observations_);
  out.write_vector(rewards_);
  out.write_vector(masks_);
  out.write_vector(terminated_);
  out.write_vector(actions_);
}

void IacLearner::load(BinaryReader& in) {
  in.expect_tag("iac");
  const auto agents = in.read<std::int32_t>(), obs_dim = in.read<std::int32_t>(), num_actions = in.read<std::int32_t>();
  if (agents != spec_.num_agents || obs_dim != spec_.obs_dim || num_actions != spec_.num_actions)
    in.fail(fmt::format("checkpoint is for {} agents, obs {}, {} actions; this learner has {}, {}, {}", agents, obs_dim,
                        num_actions, spec_.num_agents, spec_.obs_dim, spec_.num_actions));
  if (in.read_vector<int>() != config_.actor_hidden) in.fail("checkpoint has other actor hidden widths");
  if (in.read_vector<int>() != config_.critic_hidden) in.fail("checkpoint has other critic hidden widths");
  steps_ = in.read<std::int64_t>();
  episodes_ = in.read<std::int64_t>();
  updates_ = in.read<std::int64_t>();
  last_entropy_ = in.read<double>();
  nn::load_module_bytes(*networks_.actor, in.read_vector<std::uint8_t>());
  nn::load_module_bytes(*networks_.critic, in.read_vector<std::uint8_t>());
  nn::load_optimizer_bytes(*networks_.actor_optimizer, in.read_vector<std::uint8_t>());
  nn::load_optimizer_bytes(*networks_.critic_optimizer, in.read_vector<std::uint8_t>());
  observations_ = in.read_vector<float>();
  next_observations_ = in.read_vector<float>();
  rewards_ = in.read_vector<float>();
  masks_ = in.read_vector<std::uint8_t>();
  terminated_ = in.read_vector<std::uint8_t>();
  actions_ = in.read_vector<std::int32_t>();
}

std::unique_ptr<Learner> make_iac_learner(const EnvSpec& spec, const IacConfig& config, const LearnerContext& context) {
  return std::make_unique<IacLearner>(spec, config, context);
}

namespace {

AlgorithmInfo iac_info() {
  AlgorithmInfo info;
  info.name = "iac";
  info.description = "independent actor-critic (MAIAC): one masked-softmax actor and one critic per agent, on-policy";
  info.params = iac_schema();
  info.make = [](const EnvSpec& spec, const config::Params& params, const LearnerContext& context) {
    return make_iac_learner(spec, IacConfig::from_params(params), context);
  };
  return info;
}

}  // namespace

MARL_REGISTER_ALGORITHM(iac_info);

}  // namespace marl::algorithms
