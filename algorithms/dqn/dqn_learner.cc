#include "algorithms/dqn/dqn_learner.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"

namespace marl::algorithms {

template <typename TargetRule, typename Sampler>
DqnLearner<TargetRule, Sampler>::DqnLearner(const EnvSpec& spec, DqnConfig config, const LearnerContext& context)
    : spec_(spec),
      config_(std::move(config)),
      context_(context),
      device_(nn::resolve_device(config_.device)),
      members_(config_.share_parameters ? 1 : spec.num_agents),
      buffer_(ReplayStorage(static_cast<std::size_t>(config_.capacity), spec, GlobalState::kDropped),
              make_replay_sampler<Sampler>(config_, spec.num_agents)),
      sample_rng_(derive_seed(context.seed, 2)) {
  const nn::AgentNetworkOptions options = agent_q_network_options(spec_, config_, context.seed);
  nn::make_online_and_target(spec_, options, device_, online_, target_);
  optimizer_ = std::make_unique<torch::optim::Adam>(online_->parameters(),
                                                    torch::optim::AdamOptions(config_.learning_rate));
  if (config_.backend == NetworkBackend::Native)
    native_.emplace(spec_, options.mlp, config_.share_parameters, nn::AdamHyperparameters(config_.learning_rate),
                    config_.native_gemm);
}

template <typename TargetRule, typename Sampler>
torch::Tensor DqnLearner<TargetRule, Sampler>::q_values(const torch::Tensor& observations, bool target) {
  return (target ? target_ : online_).forward(observations);
}

template <typename TargetRule, typename Sampler>
double DqnLearner<TargetRule, Sampler>::epsilon() const {
  return config_.exploration_rate(episodes_, steps_);
}

template <typename TargetRule, typename Sampler>
double DqnLearner<TargetRule, Sampler>::beta() const {
  return config_.importance_exponent(episodes_, context_.total_episodes);
}

template <typename TargetRule, typename Sampler>
void DqnLearner<TargetRule, Sampler>::act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) {
  act_epsilon_greedy(spec_, view, mode, epsilon(), online_, native_ ? &*native_ : nullptr, device_, steps_, rng, actions,
                     acting_);
}

template <typename TargetRule, typename Sampler>
void DqnLearner<TargetRule, Sampler>::observe(const TransitionView& transition) {
  check_transition_finite(transition, steps_ + 1);
  buffer_.add(transition);
  ++steps_;
}

template <typename TargetRule, typename Sampler>
int DqnLearner<TargetRule, Sampler>::updates_due() {
  return config_.updates_due(buffer_.size(), steps_);
}

template <typename TargetRule, typename Sampler>
torch::Tensor DqnLearner<TargetRule, Sampler>::member_gradient_norms() const {
  torch::NoGradGuard no_grad;
  torch::Tensor squared = torch::zeros({members_}, torch::TensorOptions().device(device_));
  for (const auto& parameter : online_->parameters())
    if (parameter.grad().defined()) squared += parameter.grad().pow(2).sum({1, 2});
  return squared.sqrt();
}

template <typename TargetRule, typename Sampler>
void DqnLearner<TargetRule, Sampler>::clip_gradients_per_member(const torch::Tensor& norms) {
  // Each agent's network is clipped by its own gradient norm, as M separate networks would be.
  torch::NoGradGuard no_grad;
  const torch::Tensor scale = (config_.grad_clip_norm / (norms + 1e-6)).clamp_max(1.0).view({members_, 1, 1});
  for (auto& parameter : online_->parameters())
    if (parameter.grad().defined()) parameter.mutable_grad().mul_(scale);
}

template <typename TargetRule, typename Sampler>
Stats DqnLearner<TargetRule, Sampler>::update() {
  if (native_) return native_update();
  const int agents = spec_.num_agents;
  const int batch = config_.batch_size;
  buffer_.sample(static_cast<std::size_t>(batch), sample_rng_, BatchLayout::kAgentMajor, indices_, batch_, beta());
  const auto groups = static_cast<std::int64_t>(batch_.groups);

  const torch::Tensor observations = nn::to_tensor(batch_.observations, {agents, batch, spec_.obs_dim}, torch::kFloat, device_);
  const torch::Tensor next_observations =
      nn::to_tensor(batch_.next_observations, {agents, batch, spec_.obs_dim}, torch::kFloat, device_);
  const torch::Tensor actions = nn::to_tensor(batch_.actions, {agents, batch}, torch::kInt, device_).to(torch::kLong);
  const torch::Tensor rewards = nn::to_tensor(batch_.rewards, {agents, batch}, torch::kFloat, device_);
  const torch::Tensor next_masks = nn::to_tensor(batch_.next_masks, {agents, batch, spec_.num_actions}, torch::kUInt8, device_);
  const torch::Tensor terminated = nn::to_tensor(batch_.terminated, {groups, batch}, torch::kFloat, device_).expand({agents, batch});
  const torch::Tensor weights = nn::to_tensor(indices_.weights, {groups, batch}, torch::kFloat, device_).expand({agents, batch});

  const torch::Tensor q_taken = q_values(observations).gather(2, actions.unsqueeze(-1)).squeeze(-1);  // [M, B]
  torch::Tensor targets;
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor mask = usable_next_mask(next_masks);
    const torch::Tensor target_next = q_values(next_observations, /*target=*/true);
    const torch::Tensor online_next = TargetRule::kUsesOnlineNext ? q_values(next_observations) : torch::Tensor();
    targets = bootstrap_targets(rewards, TargetRule::next_value(online_next, target_next, mask), terminated, config_.gamma);
  }
  const torch::Tensor td = targets - q_taken;
  const torch::Tensor elementwise = config_.loss == LossKind::Huber
                                        ? torch::huber_loss(q_taken, targets, at::Reduction::None, config_.huber_delta)
                                        : td.pow(2);
  // Each agent's loss is its weighted batch mean; summing over agents keeps every agent's
  // gradient what its own network alone would get.
  const torch::Tensor agent_losses = (weights * elementwise).mean(1);  // [agents]
  const torch::Tensor loss = agent_losses.sum();

  optimizer_->zero_grad();
  loss.backward();
  const torch::Tensor grad_norms = member_gradient_norms();
  // Numerical guard, before the step so that nothing non-finite reaches the weights: the loss
  // carries every Q-value and bootstrap target of the batch, and the gradient norms are the
  // ones clipping uses. Both scalars are read for the statistics anyway.
  const double loss_value = loss.item<double>();
  const double grad_norm_mean = grad_norms.mean().item<double>();
  if (!std::isfinite(loss_value) || !std::isfinite(grad_norm_mean))
    report_update_fault(q_taken, targets, agent_losses, grad_norms, loss_value);
  if (config_.grad_clip_norm > 0) clip_gradients_per_member(grad_norms);
  optimizer_->step();
  ++updates_;
  if (config_.soft_target_update) nn::soft_update(*target_, *online_, config_.tau);
  else if (updates_ % config_.hard_update_every == 0) nn::hard_copy(*target_, *online_);

  const torch::Tensor td_host = td.detach().to(torch::kCPU).contiguous();
  update_priorities(td_host.data_ptr<float>());
  return {{"loss", loss_value},
          {"q_mean", q_taken.detach().mean().item<double>()},
          {"td_abs_mean", td_host.abs().mean().item<double>()},
          {"grad_norm", grad_norm_mean}};
}

template <typename TargetRule, typename Sampler>
void DqnLearner<TargetRule, Sampler>::update_priorities(const float* td_errors) {
  if constexpr (Sampler::kPrioritized) {
    const int agents = spec_.num_agents;
    const auto batch = static_cast<std::size_t>(config_.batch_size);
    if (indices_.groups == static_cast<std::size_t>(agents)) {
      for (int agent = 0; agent < agents; ++agent)
        buffer_.update_priorities(agent, indices_.group_slots(agent), std::span<const float>(td_errors + agent * batch, batch));
    } else {
      // One priority per transition, reduced from the agents' TD errors by the sampler.
      buffer_.update_priorities(0, indices_.group_slots(0), std::span<const float>(td_errors, agents * batch));
    }
  } else {
    (void)td_errors;
  }
}

template <typename TargetRule, typename Sampler>
Stats DqnLearner<TargetRule, Sampler>::native_update() {
  const int agents = spec_.num_agents, batch = config_.batch_size, num_actions = spec_.num_actions;
  buffer_.sample(static_cast<std::size_t>(batch), sample_rng_, BatchLayout::kAgentMajor, indices_, batch_, beta());
  const std::size_t transitions = static_cast<std::size_t>(agents) * batch;
  native_->forward(*online_.mlp(), *target_.mlp(), batch_.observations.data(), batch_.next_observations.data(), batch,
                   TargetRule::kUsesOnlineNext);

  const std::span<float> grad_output = native_->zeroed_grad_output();
  q_taken_.resize(transitions);
  targets_.resize(transitions);
  td_.resize(transitions);
  agent_losses_.assign(agents, 0.0f);
  const std::size_t weight_groups = indices_.groups, terminal_groups = batch_.groups;
  const float gamma = static_cast<float>(config_.gamma), delta = static_cast<float>(config_.huber_delta);
  double loss_value = 0.0;
  for (int agent = 0; agent < agents; ++agent) {
    double agent_loss = 0.0;
    for (int sample = 0; sample < batch; ++sample) {
      const std::size_t i = static_cast<std::size_t>(agent) * batch + sample;
      const float* target_next = native_->target_next_q(agent, sample);
      // eq. (34): the target network's largest legal value; eq. (35): the target network's value
      // of the online network's legal argmax.
      const float* chooser = TargetRule::kUsesOnlineNext ? native_->online_next_q(agent, sample) : target_next;
      const int best = legal_argmax(chooser, batch_.next_masks.data() + i * num_actions, num_actions);
      const std::size_t terminal_index = (terminal_groups == 1 ? 0 : agent) * static_cast<std::size_t>(batch) + sample;
      const std::size_t weight_index = (weight_groups == 1 ? 0 : agent) * static_cast<std::size_t>(batch) + sample;
      const float target = batch_.rewards[i] + gamma * (1.0f - batch_.terminated[terminal_index]) * target_next[best];
      const int action = batch_.actions[i];
      const float q = native_->online_q(agent, sample)[action];
      const ElementwiseLoss loss = elementwise_td_loss(q, target, config_.loss, delta);
      const float weight = indices_.weights[weight_index];
      agent_loss += static_cast<double>(weight) * loss.value;
      // The agent's loss is the weighted batch mean, so each sample's gradient carries 1 / batch.
      grad_output[i * num_actions + action] = weight * loss.slope / static_cast<float>(batch);
      q_taken_[i] = q;
      targets_[i] = target;
      td_[i] = target - q;
    }
    agent_losses_[agent] = static_cast<float>(agent_loss / batch);
    loss_value += agent_loss / batch;
  }

  // Each member's gradient norm over all its layers (what clipping and the guard use).
  const std::span<const double> member_norms = native_->backward(*online_.mlp());
  std::vector<float>& norms = clip_scales_;  // the norms first, then (clipping) the scales in place
  norms.assign(member_norms.begin(), member_norms.end());
  double norm_sum = 0.0;
  for (const float norm : norms) norm_sum += norm;
  const double grad_norm_mean = norm_sum / static_cast<double>(members_);
  if (!std::isfinite(loss_value) || !std::isfinite(grad_norm_mean)) {
    report_update_fault(tensor_copy(q_taken_, {agents, batch}), tensor_copy(targets_, {agents, batch}),
                        tensor_copy(agent_losses_, {agents}), tensor_copy(norms, {members_}), loss_value);
  }
  std::span<const float> scales;  // empty: no clipping
  if (config_.grad_clip_norm > 0) {
    for (float& norm : norms) norm = std::min(1.0f, static_cast<float>(config_.grad_clip_norm) / (norm + 1e-6f));
    scales = norms;
  }
  native_->finish(scales, *optimizer_, *online_.mlp(), config_.soft_target_update ? target_.mlp() : nullptr,
                  static_cast<float>(config_.tau));
  ++updates_;
  if (!config_.soft_target_update && updates_ % config_.hard_update_every == 0) nn::hard_copy(*target_, *online_);

  update_priorities(td_.data());
  double q_sum = 0.0, td_abs_sum = 0.0;
  for (std::size_t i = 0; i < transitions; ++i) {
    q_sum += q_taken_[i];
    td_abs_sum += std::abs(td_[i]);
  }
  return {{"loss", loss_value},
          {"q_mean", q_sum / static_cast<double>(transitions)},
          {"td_abs_mean", td_abs_sum / static_cast<double>(transitions)},
          {"grad_norm", grad_norm_mean}};
}

template <typename TargetRule, typename Sampler>
void DqnLearner<TargetRule, Sampler>::report_update_fault(const torch::Tensor& q_taken, const torch::Tensor& targets,
                                                          const torch::Tensor& agent_losses,
                                                          const torch::Tensor& grad_norms, double loss_value) const {
  NumericalFault fault;
  fault.where = "update";
  fault.update = updates_ + 1;
  fault.total_step = steps_;
  fault.values["loss"] = loss_value;
  // The most specific cause first: a target (reward or next-state Q), a Q-value of the batch,
  // the loss itself (an overflowing squared TD error), then the gradient.
  const std::int64_t target_agent = nn::first_non_finite_row(targets);
  const std::int64_t q_agent = nn::first_non_finite_row(q_taken);
  const std::int64_t loss_agent = nn::first_non_finite_row(agent_losses);
  const std::int64_t grad_member = nn::first_non_finite_row(grad_norms);
  if (target_agent >= 0) {
    fault.quantity = "bootstrap_target";
    fault.agent = static_cast<int>(target_agent);
  } else if (q_agent >= 0) {
    fault.quantity = "q_value";
    fault.agent = static_cast<int>(q_agent);
  } else if (loss_agent >= 0) {
    fault.quantity = "loss";
    fault.agent = static_cast<int>(loss_agent);
  } else {
    fault.quantity = "gradient_norm";
    // With one shared network the gradient belongs to no single agent.
    fault.agent = config_.share_parameters ? -1 : static_cast<int>(grad_member);
  }
  if (fault.agent >= 0) {
    fault.values["agent_loss"] = agent_losses[fault.agent].item<double>();
    fault.values["q_abs_max"] = nn::row_abs_max(q_taken, fault.agent);
    fault.values["target_abs_max"] = nn::row_abs_max(targets, fault.agent);
  }
  const std::int64_t member = config_.share_parameters ? 0 : std::max(fault.agent, 0);
  fault.values["grad_norm"] = grad_norms[member].item<double>();
  throw NumericalError(fault);
}

template <typename TargetRule, typename Sampler>
InferenceCost DqnLearner<TargetRule, Sampler>::inference_cost() const {
  // Every agent runs one sample through the online network; the target network never acts.
  return nn::agent_network_cost(online_, spec_.num_agents, "q_network");
}

template <typename TargetRule, typename Sampler>
std::optional<ExportedNetwork> DqnLearner<TargetRule, Sampler>::export_acting_network() const {
  return nn::export_agent_network(online_, "q_network", config_.share_parameters);
}

template <typename TargetRule, typename Sampler>
std::unique_ptr<Learner> DqnLearner<TargetRule, Sampler>::acting_copy(const EnvSpec& spec) const {
  nn::check_network_takes(online_, spec_, spec);
  auto copy = std::make_unique<DqnLearner>(spec, acting_only(config_), context_);
  copy_acting_state(online_, copy->online_, copy->target_);
  copy->steps_ = steps_;
  copy->episodes_ = episodes_;
  copy->updates_ = updates_;
  return copy;
}

template <typename TargetRule, typename Sampler>
Stats DqnLearner<TargetRule, Sampler>::end_episode() {
  ++episodes_;
  return {};
}

template <typename TargetRule, typename Sampler>
Stats DqnLearner<TargetRule, Sampler>::diagnostics() const {
  Stats stats{{"epsilon", epsilon()}, {"replay_size", static_cast<double>(buffer_.size())}};
  if constexpr (Sampler::kPrioritized) stats["beta"] = beta();
  return stats;
}

template <typename TargetRule, typename Sampler>
void DqnLearner<TargetRule, Sampler>::save(BinaryWriter& out) const {
  out.write_tag(fmt::format("dqn/{}/{}", TargetRule::kName, Sampler::kPrioritized ? "prioritized" : "uniform"));
  out.write<std::int32_t>(spec_.num_agents);
  out.write<std::int32_t>(spec_.obs_dim);
  out.write<std::int32_t>(spec_.num_actions);
  out.write_vector(config_.hidden);
  out.write<std::int64_t>(steps_);
  out.write<std::int64_t>(episodes_);
  out.write<std::int64_t>(updates_);
  write_rng_state(out, sample_rng_.state());
  out.write_vector(nn::save_module_bytes(*online_));
  out.write_vector(nn::save_module_bytes(*target_));
  out.write_vector(nn::save_optimizer_bytes(*optimizer_));
  buffer_.save(out);
}

template <typename TargetRule, typename Sampler>
void DqnLearner<TargetRule, Sampler>::load(BinaryReader& in) {
  in.expect_tag(fmt::format("dqn/{}/{}", TargetRule::kName, Sampler::kPrioritized ? "prioritized" : "uniform"));
  const auto agents = in.read<std::int32_t>(), obs_dim = in.read<std::int32_t>(), num_actions = in.read<std::int32_t>();
  if (agents != spec_.num_agents || obs_dim != spec_.obs_dim || num_actions != spec_.num_actions)
    in.fail(fmt::format("checkpoint is for {} agents, obs {}, {} actions; this learner has {}, {}, {}", agents, obs_dim,
                        num_actions, spec_.num_agents, spec_.obs_dim, spec_.num_actions));
  if (in.read_vector<int>() != config_.hidden) in.fail("checkpoint has other hidden layer widths");
  steps_ = in.read<std::int64_t>();
  episodes_ = in.read<std::int64_t>();
  updates_ = in.read<std::int64_t>();
  sample_rng_.set_state(read_rng_state(in));
  nn::load_module_bytes(*online_, in.read_vector<std::uint8_t>());
  nn::load_module_bytes(*target_, in.read_vector<std::uint8_t>());
  nn::load_optimizer_bytes(*optimizer_, in.read_vector<std::uint8_t>());
  buffer_.load(in);
}

template class DqnLearner<DqnTarget, UniformSampler>;
template class DqnLearner<DqnTarget, PrioritizedSampler>;
template class DqnLearner<DoubleDqnTarget, UniformSampler>;
template class DqnLearner<DoubleDqnTarget, PrioritizedSampler>;

std::unique_ptr<Learner> make_dqn_learner(const EnvSpec& spec, const DqnConfig& config, const LearnerContext& context) {
  const bool prioritized = config.replay == ReplayKind::Prioritized;
  if (config.target == TargetRuleKind::Double) {
    if (prioritized) return std::make_unique<DqnLearner<DoubleDqnTarget, PrioritizedSampler>>(spec, config, context);
    return std::make_unique<DqnLearner<DoubleDqnTarget, UniformSampler>>(spec, config, context);
  }
  if (prioritized) return std::make_unique<DqnLearner<DqnTarget, PrioritizedSampler>>(spec, config, context);
  return std::make_unique<DqnLearner<DqnTarget, UniformSampler>>(spec, config, context);
}

namespace {

AlgorithmInfo dqn_info() {
  AlgorithmInfo info;
  info.name = "dqn";
  info.description = "multi-agent DQN / Double DQN with uniform or prioritized replay, one Q-network per agent";
  info.params = dqn_schema();
  info.make = [](const EnvSpec& spec, const config::Params& params, const LearnerContext& context) {
    return make_dqn_learner(spec, DqnConfig::from_params(params), context);
  };
  return info;
}

}  // namespace

MARL_REGISTER_ALGORITHM(dqn_info);

}  // namespace marl::algorithms
