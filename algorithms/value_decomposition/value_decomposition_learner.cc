#include "algorithms/value_decomposition/value_decomposition_learner.h"

#include <fmt/format.h>

#include <cmath>

#include "algorithms/q_learning/bootstrap_targets.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"

namespace marl::algorithms {
namespace {

const char* mixer_name(MixerKind mixer) { return mixer == MixerKind::Qmix ? "qmix" : "vdn"; }

}  // namespace

template <typename Sampler>
ValueDecompositionLearner<Sampler>::ValueDecompositionLearner(const EnvSpec& spec, ValueDecompositionConfig config,
                                                              const LearnerContext& context)
    : spec_(spec),
      config_(std::move(config)),
      context_(context),
      device_(nn::resolve_device(config_.device)),
      members_(config_.share_parameters ? 1 : spec.num_agents),
      // Only QMIX's mixer reads the global state; VDN's sum does not.
      buffer_(ReplayStorage(static_cast<std::size_t>(config_.capacity), spec,
                            config_.mixer == MixerKind::Qmix ? GlobalState::kKept : GlobalState::kDropped),
              make_replay_sampler<Sampler>(config_, spec.num_agents)),
      sample_rng_(derive_seed(context.seed, 2)) {
  const nn::AgentNetworkOptions options = agent_q_network_options(spec_, config_, context.seed);
  nn::make_online_and_target(spec_, options, device_, online_, target_);
  parameters_ = online_->parameters();
  if (config_.mixer == MixerKind::Qmix) {
    QmixMixerOptions mixing;
    mixing.agents = spec_.num_agents;
    mixing.state_dim = mixer_input_dim();
    mixing.embed_dim = config_.mixing_embed;
    mixing.hypernet_hidden = config_.hypernet_hidden;
    mixing.seed = derive_seed(context.seed, 3);
    mixer_ = QmixMixer(mixing);
    target_mixer_ = QmixMixer(mixing);
    nn::hard_copy(*target_mixer_, *mixer_);
    mixer_->to(device_);
    target_mixer_->to(device_);
    for (auto& parameter : target_mixer_->parameters()) parameter.set_requires_grad(false);
    for (const auto& parameter : mixer_->parameters()) parameters_.push_back(parameter);
  }
  optimizer_ = std::make_unique<torch::optim::Adam>(parameters_, torch::optim::AdamOptions(config_.learning_rate));
  if (config_.backend == NetworkBackend::Native)
    native_.emplace(spec_, options.mlp, config_.share_parameters, nn::AdamHyperparameters(config_.learning_rate),
                    config_.native_gemm);
}

template <typename Sampler>
int ValueDecompositionLearner<Sampler>::mixer_input_dim() const {
  return global_state_size(spec_);
}

template <typename Sampler>
torch::Tensor ValueDecompositionLearner<Sampler>::agent_q_values(const torch::Tensor& observations, bool target) {
  return (target ? target_ : online_).forward(observations);
}

template <typename Sampler>
torch::Tensor ValueDecompositionLearner<Sampler>::mix(const torch::Tensor& agent_values, const torch::Tensor& inputs,
                                                      bool target) {
  if (config_.mixer == MixerKind::Vdn) return vdn_mix(agent_values);
  return (target ? target_mixer_ : mixer_)->forward(agent_values, inputs);
}

template <typename Sampler>
double ValueDecompositionLearner<Sampler>::epsilon() const {
  return config_.exploration_rate(episodes_, steps_);
}

template <typename Sampler>
double ValueDecompositionLearner<Sampler>::beta() const {
  return config_.importance_exponent(episodes_, context_.total_episodes);
}

template <typename Sampler>
void ValueDecompositionLearner<Sampler>::act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) {
  act_epsilon_greedy(spec_, view, mode, epsilon(), online_, native_ ? &*native_ : nullptr, device_, steps_, rng, actions,
                     acting_);
}

template <typename Sampler>
void ValueDecompositionLearner<Sampler>::observe(const TransitionView& transition) {
  check_transition_finite(transition, steps_ + 1);
  buffer_.add(transition);
  ++steps_;
}

template <typename Sampler>
int ValueDecompositionLearner<Sampler>::updates_due() {
  return config_.updates_due(buffer_.size(), steps_);
}

template <typename Sampler>
torch::Tensor ValueDecompositionLearner<Sampler>::mixer_inputs(const std::vector<float>& state,
                                                               const torch::Tensor& observations) const {
  const auto batch = observations.size(1);
  if (spec_.state_dim > 0) return nn::to_tensor(state, {batch, spec_.state_dim}, torch::kFloat, device_);
  return observations.transpose(0, 1).reshape({batch, -1});  // [B, M * obs_dim]
}

template <typename Sampler>
double ValueDecompositionLearner<Sampler>::gradient_norm() const {
  // Each parameter's sum in float, added up in double on the device and read once (a read per
  // parameter would wait on a GPU for each).
  torch::NoGradGuard no_grad;
  torch::Tensor squared = torch::zeros({}, torch::TensorOptions().dtype(torch::kDouble).device(device_));
  for (const auto& parameter : parameters_)
    if (parameter.grad().defined()) squared += parameter.grad().pow(2).sum().to(torch::kDouble);
  return std::sqrt(squared.item<double>());
}

template <typename Sampler>
Stats ValueDecompositionLearner<Sampler>::update() {
  if (native_) return native_update();
  const int agents = spec_.num_agents, batch = config_.batch_size;
  buffer_.sample(static_cast<std::size_t>(batch), sample_rng_, BatchLayout::kAgentMajor, indices_, batch_, beta());

  const torch::Tensor observations = nn::to_tensor(batch_.observations, {agents, batch, spec_.obs_dim}, torch::kFloat, device_);
  const torch::Tensor next_observations =
      nn::to_tensor(batch_.next_observations, {agents, batch, spec_.obs_dim}, torch::kFloat, device_);
  const torch::Tensor actions = nn::to_tensor(batch_.actions, {agents, batch}, torch::kInt, device_).to(torch::kLong);
  const torch::Tensor rewards = nn::to_tensor(batch_.rewards, {agents, batch}, torch::kFloat, device_);
  const torch::Tensor next_masks = nn::to_tensor(batch_.next_masks, {agents, batch, spec_.num_actions}, torch::kUInt8, device_);
  const torch::Tensor terminated = nn::to_tensor(batch_.terminated, {batch}, torch::kFloat, device_);
  const torch::Tensor weights = nn::to_tensor(indices_.weights, {batch}, torch::kFloat, device_);
  const bool reads_state = config_.mixer == MixerKind::Qmix;  // VDN's sum reads no mixer input
  const torch::Tensor states = reads_state ? mixer_inputs(batch_.state, observations) : torch::Tensor();
  const torch::Tensor next_states = reads_state ? mixer_inputs(batch_.next_state, next_observations) : torch::Tensor();

  const torch::Tensor q_taken = agent_q_values(observations).gather(2, actions.unsqueeze(-1)).squeeze(-1);  // [M, B]
  const torch::Tensor q_total = mix(q_taken.transpose(0, 1), states);                                      // [B]
  torch::Tensor targets;
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor mask = usable_next_mask(next_masks);
    const torch::Tensor target_next = agent_q_values(next_observations, /*target=*/true);
    const torch::Tensor next_values = config_.target == TargetRuleKind::Double
                                          ? DoubleDqnTarget::next_value(agent_q_values(next_observations), target_next, mask)
                                          : DqnTarget::next_value(torch::Tensor(), target_next, mask);  // [M, B]
    const torch::Tensor next_total = mix(next_values.transpose(0, 1), next_states, /*target=*/true);
    const torch::Tensor team_rewards = config_.team_reward == TeamReward::Sum ? rewards.sum(0) : rewards.mean(0);
    targets = bootstrap_targets(team_rewards, next_total, terminated, config_.gamma);
  }
  const torch::Tensor td = targets - q_total;
  const torch::Tensor elementwise = config_.loss == LossKind::Huber
                                        ? torch::huber_loss(q_total, targets, at::Reduction::None, config_.huber_delta)
                                        : td.pow(2);
  const torch::Tensor loss = (weights * elementwise).mean();

  optimizer_->zero_grad();
  loss.backward();
  const double grad_norm = gradient_norm();
  // Numerical guard, before the step: the loss carries every value and target of the batch.
  const double loss_value = loss.item<double>();
  if (!std::isfinite(loss_value) || !std::isfinite(grad_norm))
    report_update_fault(q_taken, q_total, targets, loss_value, grad_norm);
  if (config_.grad_clip_norm > 0 && grad_norm > config_.grad_clip_norm) {
    torch::NoGradGuard no_grad;
    const double scale = config_.grad_clip_norm / (grad_norm + 1e-6);
    for (auto& parameter : parameters_)
      if (parameter.grad().defined()) parameter.mutable_grad().mul_(scale);
  }
  optimizer_->step();
  ++updates_;
  const bool copy = !config_.soft_target_update && updates_ % config_.hard_update_every == 0;
  if (config_.soft_target_update) nn::soft_update(*target_, *online_, config_.tau);
  else if (copy) nn::hard_copy(*target_, *online_);
  if (mixer_) {
    if (config_.soft_target_update) nn::soft_update(*target_mixer_, *mixer_, config_.tau);
    else if (copy) nn::hard_copy(*target_mixer_, *mixer_);
  }

  const torch::Tensor td_host = td.detach().to(torch::kCPU).contiguous();
  if constexpr (Sampler::kPrioritized)
    buffer_.update_priorities(0, indices_.group_slots(0),
                              std::span<const float>(td_host.data_ptr<float>(), static_cast<std::size_t>(batch)));
  return {{"loss", loss_value},
          {"q_total_mean", q_total.detach().mean().item<double>()},
          {"q_mean", q_taken.detach().mean().item<double>()},
          {"td_abs_mean", td_host.abs().mean().item<double>()},
          {"grad_norm", grad_norm}};
}

template <typename Sampler>
Stats ValueDecompositionLearner<Sampler>::native_update() {
  const int agents = spec_.num_agents, batch = config_.batch_size, num_actions = spec_.num_actions;
  buffer_.sample(static_cast<std::size_t>(batch), sample_rng_, BatchLayout::kAgentMajor, indices_, batch_, beta());
  const bool double_target = config_.target == TargetRuleKind::Double;
  native_->forward(*online_.mlp(), *target_.mlp(), batch_.observations.data(), batch_.next_observations.data(), batch,
                   double_target);

  const std::span<float> grad_output = native_->zeroed_grad_output();
  q_taken_.resize(static_cast<std::size_t>(agents) * batch);
  q_total_.resize(static_cast<std::size_t>(batch));
  targets_.resize(static_cast<std::size_t>(batch));
  td_.resize(static_cast<std::size_t>(batch));
  const float gamma = static_cast<float>(config_.gamma), delta = static_cast<float>(config_.huber_delta);
  double loss_sum = 0.0;
  for (int sample = 0; sample < batch; ++sample) {
    // Q_tot = sum_m Q_m, and its bootstrap: the sum of each agent's next value, chosen as dqn's
    // target rules choose it.
    float q_total = 0.0f, next_total = 0.0f, team_reward = 0.0f;
    for (int agent = 0; agent < agents; ++agent) {
      const std::size_t i = static_cast<std::size_t>(agent) * batch + sample;
      const float* target_next = native_->target_next_q(agent, sample);
      const float* chooser = double_target ? native_->online_next_q(agent, sample) : target_next;
      next_total += target_next[legal_argmax(chooser, batch_.next_masks.data() + i * num_actions, num_actions)];
      q_taken_[i] = native_->online_q(agent, sample)[batch_.actions[i]];
      q_total += q_taken_[i];
      team_reward += batch_.rewards[i];
    }
    if (config_.team_reward == TeamReward::Mean) team_reward /= static_cast<float>(agents);
    const float target = team_reward + gamma * (1.0f - batch_.terminated[sample]) * next_total;
    const ElementwiseLoss loss = elementwise_td_loss(q_total, target, config_.loss, delta);
    const float weight = indices_.weights[sample];
    loss_sum += static_cast<double>(weight) * loss.value;
    // The loss is the weighted batch mean, and dQ_tot / dQ_m = 1 for every agent.
    const float slope = weight * loss.slope / static_cast<float>(batch);
    for (int agent = 0; agent < agents; ++agent) {
      const std::size_t i = static_cast<std::size_t>(agent) * batch + sample;
      grad_output[i * num_actions + batch_.actions[i]] = slope;
    }
    q_total_[sample] = q_total;
    targets_[sample] = target;
    td_[sample] = target - q_total;
  }
  const double loss_value = loss_sum / batch;

  // One norm over every network together (VDN clips them as one), from each member's.
  double squared = 0.0;
  for (const double norm : native_->backward(*online_.mlp())) squared += norm * norm;
  const double grad_norm = std::sqrt(squared);
  if (!std::isfinite(loss_value) || !std::isfinite(grad_norm)) {
    report_update_fault(tensor_copy(q_taken_, {agents, batch}), tensor_copy(q_total_, {batch}),
                        tensor_copy(targets_, {batch}), loss_value, grad_norm);
  }
  clip_scales_.clear();  // empty: no clipping
  if (config_.grad_clip_norm > 0 && grad_norm > config_.grad_clip_norm)
    clip_scales_.assign(static_cast<std::size_t>(native_->members()),
                        static_cast<float>(config_.grad_clip_norm / (grad_norm + 1e-6)));
  native_->finish(clip_scales_, *optimizer_, *online_.mlp(), config_.soft_target_update ? target_.mlp() : nullptr,
                  static_cast<float>(config_.tau));
  ++updates_;
  if (!config_.soft_target_update && updates_ % config_.hard_update_every == 0) nn::hard_copy(*target_, *online_);

  if constexpr (Sampler::kPrioritized) buffer_.update_priorities(0, indices_.group_slots(0), td_);
  double q_sum = 0.0, q_total_sum = 0.0, td_abs_sum = 0.0;
  for (const float q : q_taken_) q_sum += q;
  for (int sample = 0; sample < batch; ++sample) {
    q_total_sum += q_total_[sample];
    td_abs_sum += std::abs(td_[sample]);
  }
  return {{"loss", loss_value},
          {"q_total_mean", q_total_sum / batch},
          {"q_mean", q_sum / static_cast<double>(q_taken_.size())},
          {"td_abs_mean", td_abs_sum / batch},
          {"grad_norm", grad_norm}};
}

template <typename Sampler>
void ValueDecompositionLearner<Sampler>::report_update_fault(const torch::Tensor& q_taken, const torch::Tensor& q_total,
                                                             const torch::Tensor& targets, double loss_value,
                                                             double grad_norm) const {
  NumericalFault fault;
  fault.where = "update";
  fault.update = updates_ + 1;
  fault.total_step = steps_;
  fault.values["loss"] = loss_value;
  fault.values["grad_norm"] = grad_norm;
  // The most specific cause first: a bootstrap target (a reward or a next-state value), an
  // agent's Q-value (naming the agent), the mixed value, the loss, then the gradient.
  const std::int64_t q_agent = nn::first_non_finite_row(q_taken.detach());
  if (nn::first_non_finite_row(targets.unsqueeze(0)) >= 0) {
    fault.quantity = "bootstrap_target";
    fault.values["target_abs_max"] = nn::row_abs_max(targets.unsqueeze(0), 0);
  } else if (q_agent >= 0) {
    fault.quantity = "q_value";
    fault.agent = static_cast<int>(q_agent);
    fault.values["q_abs_max"] = nn::row_abs_max(q_taken.detach(), q_agent);
  } else if (nn::first_non_finite_row(q_total.detach().unsqueeze(0)) >= 0) {
    fault.quantity = "q_total";
    fault.values["q_total_abs_max"] = nn::row_abs_max(q_total.detach().unsqueeze(0), 0);
  } else if (!std::isfinite(loss_value)) {
    fault.quantity = "loss";
  } else {
    fault.quantity = "gradient_norm";
  }
  throw NumericalError(fault);
}

template <typename Sampler>
std::unique_ptr<Learner> ValueDecompositionLearner<Sampler>::acting_copy(const EnvSpec& spec) const {
  nn::check_network_takes(online_, spec_, spec);
  if (config_.mixer == MixerKind::Qmix && global_state_size(spec) != global_state_size(spec_))
    throw Error(fmt::format("qmix's mixer reads the global state ({} entries when trained, {} in this setting); only "
                            "vdn's agents act on other sizes",
                            global_state_size(spec_), global_state_size(spec)));
  auto copy = std::make_unique<ValueDecompositionLearner>(spec, acting_only(config_), context_);
  copy_acting_state(online_, copy->online_, copy->target_);
  if (config_.mixer == MixerKind::Qmix) {
    nn::load_module_bytes(*copy->mixer_, nn::save_module_bytes(*mixer_));
    nn::hard_copy(*copy->target_mixer_, *copy->mixer_);
  }
  copy->steps_ = steps_;
  copy->episodes_ = episodes_;
  copy->updates_ = updates_;
  return copy;
}

template <typename Sampler>
InferenceCost ValueDecompositionLearner<Sampler>::inference_cost() const {
  return nn::agent_network_cost(online_, spec_.num_agents, "q_network");  // the agents' networks act, the mixer does not
}

template <typename Sampler>
Stats ValueDecompositionLearner<Sampler>::end_episode() {
  ++episodes_;
  return {};
}

template <typename Sampler>
Stats ValueDecompositionLearner<Sampler>::diagnostics() const {
  Stats stats{{"epsilon", epsilon()}, {"replay_size", static_cast<double>(buffer_.size())}};
  if constexpr (Sampler::kPrioritized) stats["beta"] = beta();
  return stats;
}

template <typename Sampler>
void ValueDecompositionLearner<Sampler>::save(BinaryWriter& out) const {
  out.write_tag(fmt::format("{}/{}", mixer_name(config_.mixer), Sampler::kPrioritized ? "prioritized" : "uniform"));
  out.write<std::int32_t>(spec_.num_agents);
  out.write<std::int32_t>(spec_.obs_dim);
  out.write<std::int32_t>(spec_.num_actions);
  out.write<std::int32_t>(mixer_input_dim());
  out.write_vector(config_.hidden);
  out.write<std::int64_t>(steps_);
  out.write<std::int64_t>(episodes_);
  out.write<std::int64_t>(updates_);
  write_rng_state(out, sample_rng_.state());
  out.write_vector(nn::save_module_bytes(*online_));
  out.write_vector(nn::save_module_bytes(*target_));
  if (mixer_) {
    out.write_vector(nn::save_module_bytes(*mixer_));
    out.write_vector(nn::save_module_bytes(*target_mixer_));
  }
  out.write_vector(nn::save_optimizer_bytes(*optimizer_));
  buffer_.save(out);
}

template <typename Sampler>
void ValueDecompositionLearner<Sampler>::load(BinaryReader& in) {
  in.expect_tag(fmt::format("{}/{}", mixer_name(config_.mixer), Sampler::kPrioritized ? "prioritized" : "uniform"));
  const auto agents = in.read<std::int32_t>(), obs_dim = in.read<std::int32_t>(), num_actions = in.read<std::int32_t>();
  const auto mixer_inputs = in.read<std::int32_t>();
  if (agents != spec_.num_agents || obs_dim != spec_.obs_dim || num_actions != spec_.num_actions ||
      mixer_inputs != mixer_input_dim())
    in.fail(fmt::format("checkpoint is for {} agents, obs {}, {} actions, state {}; this learner has {}, {}, {}, {}",
                        agents, obs_dim, num_actions, mixer_inputs, spec_.num_agents, spec_.obs_dim, spec_.num_actions,
                        mixer_input_dim()));
  if (in.read_vector<int>() != config_.hidden) in.fail("checkpoint has other hidden layer widths");
  steps_ = in.read<std::int64_t>();
  episodes_ = in.read<std::int64_t>();
  updates_ = in.read<std::int64_t>();
  sample_rng_.set_state(read_rng_state(in));
  nn::load_module_bytes(*online_, in.read_vector<std::uint8_t>());
  nn::load_module_bytes(*target_, in.read_vector<std::uint8_t>());
  if (mixer_) {
    nn::load_module_bytes(*mixer_, in.read_vector<std::uint8_t>());
    nn::load_module_bytes(*target_mixer_, in.read_vector<std::uint8_t>());
  }
  nn::load_optimizer_bytes(*optimizer_, in.read_vector<std::uint8_t>());
  buffer_.load(in);
}

template class ValueDecompositionLearner<UniformSampler>;
template class ValueDecompositionLearner<PrioritizedSampler>;

std::unique_ptr<Learner> make_value_decomposition_learner(const EnvSpec& spec, const ValueDecompositionConfig& config,
                                                          const LearnerContext& context) {
  if (config.replay == ReplayKind::Prioritized)
    return std::make_unique<ValueDecompositionLearner<PrioritizedSampler>>(spec, config, context);
  return std::make_unique<ValueDecompositionLearner<UniformSampler>>(spec, config, context);
}

namespace {

AlgorithmInfo value_decomposition_info(MixerKind mixer) {
  AlgorithmInfo info;
  info.name = mixer_name(mixer);
  info.description = mixer == MixerKind::Qmix
                         ? "QMIX: per-agent Q-networks mixed monotonically by hypernetworks of the global state, "
                           "trained on the team reward"
                         : "VDN: per-agent Q-networks whose sum is trained on the team reward";
  info.params = mixer == MixerKind::Qmix ? qmix_schema() : vdn_schema();
  info.make = [mixer](const EnvSpec& spec, const config::Params& params, const LearnerContext& context) {
    return make_value_decomposition_learner(spec, ValueDecompositionConfig::from_params(params, mixer), context);
  };
  return info;
}

AlgorithmInfo vdn_info() { return value_decomposition_info(MixerKind::Vdn); }
AlgorithmInfo qmix_info() { return value_decomposition_info(MixerKind::Qmix); }

}  // namespace

MARL_REGISTER_ALGORITHM(vdn_info);
MARL_REGISTER_ALGORITHM(qmix_info);

}  // namespace marl::algorithms
