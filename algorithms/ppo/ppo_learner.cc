#include "algorithms/ppo/ppo_learner.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "algorithms/actor_critic/actor_critic_step.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"

namespace marl::algorithms {

torch::Tensor clipped_surrogate(const torch::Tensor& ratio, const torch::Tensor& advantage, double clip) {
  return torch::min(ratio * advantage, torch::clamp(ratio, 1.0 - clip, 1.0 + clip) * advantage);
}

std::vector<float> generalized_advantages(const std::vector<float>& rewards, const std::vector<float>& values,
                                          const std::vector<float>& next_values,
                                          const std::vector<std::uint8_t>& terminated, double gamma, double lambda) {
  const std::size_t length = rewards.size();
  std::vector<float> advantages(length, 0.0f);
  double running = 0.0;  // A_{t+1}
  for (std::size_t i = length; i-- > 0;) {
    const double continues = terminated[i] ? 0.0 : 1.0;
    const double delta = rewards[i] + gamma * continues * next_values[i] - values[i];
    // The stream ends after its last transition: nothing beyond it to carry back.
    running = delta + gamma * lambda * continues * (i + 1 < length ? running : 0.0);
    advantages[i] = static_cast<float>(running);
  }
  return advantages;
}

void RunningMoments::add(const float* values, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    count += 1.0;
    const double delta = values[i] - mean;
    mean += delta / count;
    m2 += delta * (values[i] - mean);
  }
}

double RunningMoments::stddev() const { return count > 1 ? std::max(std::sqrt(m2 / count), 1e-6) : 1.0; }

PpoLearner::PpoLearner(const EnvSpec& spec, PpoConfig config, const LearnerContext& context)
    : spec_(spec),
      config_(std::move(config)),
      context_(context),
      device_(nn::resolve_device(config_.device)),
      // A shared actor and critic read the one-hot agent id after their input.
      networks_(ac::make_actor_critic(config_, spec_,
                                      {.members = config_.share_parameters ? 1 : spec_.num_agents,
                                       .actor_input_dim = spec_.obs_dim + (config_.share_parameters ? spec_.num_agents : 0),
                                       .num_actions = spec_.num_actions,
                                       .critic_input_dim =
                                           critic_input_dim() + (config_.share_parameters ? spec_.num_agents : 0),
                                       .shared = config_.share_parameters},
                                      context.seed, device_)),
      minibatch_rng_(derive_seed(context.seed, 5)),
      streams_(static_cast<std::size_t>(config_.num_envs)) {}

std::unique_ptr<Learner> PpoLearner::acting_copy(const EnvSpec& spec) const {
  nn::check_network_takes(networks_.actor, spec_, spec);
  auto copy = std::make_unique<PpoLearner>(spec, config_, context_);
  ac::copy_trained_actor(networks_, copy->networks_);
  copy->steps_ = steps_;
  copy->episodes_ = episodes_;
  copy->updates_ = updates_;
  return copy;
}

int PpoLearner::critic_input_dim() const {
  if (config_.critic_input == CriticInput::Observation) return spec_.obs_dim;
  return global_state_size(spec_);
}

torch::Tensor PpoLearner::policy(const torch::Tensor& observations, const torch::Tensor& masks) {
  return nn::masked_softmax(networks_.actor.forward(observations), masks);
}

torch::Tensor PpoLearner::values(const torch::Tensor& observations, const torch::Tensor& states) {
  const torch::Tensor input = config_.critic_input == CriticInput::Observation
                                  ? observations
                                  : states.unsqueeze(0).expand({spec_.num_agents, states.size(0), states.size(1)});
  return nn::agent_network_forward(*networks_.critic, input, config_.share_parameters).squeeze(-1);
}

void PpoLearner::act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) {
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

void PpoLearner::observe(const TransitionView& t) {
  check_transition_finite(t, steps_ + 1);
  if (t.stream < 0 || t.stream >= config_.num_envs)
    throw Error(fmt::format("{}: a transition of environment copy {} reached a learner collecting from {} (num_envs)",
                            spec_.name, t.stream, config_.num_envs));
  Stream& s = streams_[static_cast<std::size_t>(t.stream)];
  s.observations.insert(s.observations.end(), t.observations.begin(), t.observations.end());
  s.next_observations.insert(s.next_observations.end(), t.next_observations.begin(), t.next_observations.end());
  if (config_.critic_input == CriticInput::State) {
    const std::span<const float> state = global_state(spec_, t), next_state = next_global_state(spec_, t);
    s.states.insert(s.states.end(), state.begin(), state.end());
    s.next_states.insert(s.next_states.end(), next_state.begin(), next_state.end());
  }
  s.masks.insert(s.masks.end(), t.masks.begin(), t.masks.end());
  s.actions.insert(s.actions.end(), t.actions.begin(), t.actions.end());
  s.rewards.insert(s.rewards.end(), t.rewards.begin(), t.rewards.end());
  s.terminated.push_back(t.terminated ? 1 : 0);
  s.open = !(t.terminated || t.truncated);
  ++steps_;
}

std::size_t PpoLearner::rollout_length() const {
  std::size_t total = 0;
  for (const Stream& s : streams_) total += s.length();
  return total;
}

Stats PpoLearner::end_episode() {
  ++episodes_;
  // One update per round: once every copy's episode has ended.
  const bool any_open = std::any_of(streams_.begin(), streams_.end(), [](const Stream& s) { return s.open; });
  return !any_open && rollout_length() > 0 ? update_rollout() : Stats{};
}

Stats PpoLearner::update() { return rollout_length() > 0 ? update_rollout() : Stats{}; }

void PpoLearner::clear_rollout() {
  for (Stream& s : streams_) s = Stream{};
}

Stats PpoLearner::update_rollout() {
  const int agents = spec_.num_agents, num_actions = spec_.num_actions, obs_dim = spec_.obs_dim;
  const bool central = config_.critic_input == CriticInput::State;
  const int state_dim = central ? critic_input_dim() : 0;
  // The streams side by side, transition-major [N, ...].
  std::vector<float> observations, next_observations, states, next_states, rewards;
  std::vector<std::uint8_t> masks;
  std::vector<std::int32_t> actions;
  for (const Stream& s : streams_) {
    observations.insert(observations.end(), s.observations.begin(), s.observations.end());
    next_observations.insert(next_observations.end(), s.next_observations.begin(), s.next_observations.end());
    states.insert(states.end(), s.states.begin(), s.states.end());
    next_states.insert(next_states.end(), s.next_states.begin(), s.next_states.end());
    rewards.insert(rewards.end(), s.rewards.begin(), s.rewards.end());
    masks.insert(masks.end(), s.masks.begin(), s.masks.end());
    actions.insert(actions.end(), s.actions.begin(), s.actions.end());
  }
  const auto n = static_cast<std::int64_t>(rollout_length());
  const auto agent_major = [&](const auto& host, torch::IntArrayRef shape, torch::ScalarType type) {
    return ac::to_tensor(host, shape, type, device_).transpose(0, 1).contiguous();
  };
  const torch::Tensor obs = agent_major(observations, {n, agents, obs_dim}, torch::kFloat);
  const torch::Tensor next_obs = agent_major(next_observations, {n, agents, obs_dim}, torch::kFloat);
  const torch::Tensor mask = agent_major(masks, {n, agents, num_actions}, torch::kUInt8);
  const torch::Tensor action = agent_major(actions, {n, agents}, torch::kInt).to(torch::kLong);
  const torch::Tensor state = central ? ac::to_tensor(states, {n, state_dim}, torch::kFloat, device_) : torch::Tensor();
  const torch::Tensor next_state =
      central ? ac::to_tensor(next_states, {n, state_dim}, torch::kFloat, device_) : torch::Tensor();

  // The rollout's values and log-probabilities under the networks that collected it.
  torch::Tensor old_values, old_log_probabilities, next_values;
  {
    torch::NoGradGuard no_grad;
    old_values = values(obs, state);  // [M, N], normalised units
    next_values = values(next_obs, next_state);
    old_log_probabilities = nn::masked_log_softmax(networks_.actor.forward(obs), mask)
                                .gather(2, action.unsqueeze(-1))
                                .squeeze(-1);
  }
  const double scale = config_.value_normalization ? moments_.stddev() : 1.0;
  const double shift = config_.value_normalization ? moments_.mean : 0.0;
  const torch::Tensor host_values = (old_values * scale + shift).to(torch::kCPU).contiguous();
  const torch::Tensor host_next = (next_values * scale + shift).to(torch::kCPU).contiguous();
  std::vector<float> advantages_host(static_cast<std::size_t>(agents * n)), returns_host(advantages_host.size());
  std::int64_t offset = 0;
  for (const Stream& s : streams_) {
    const auto length = static_cast<std::int64_t>(s.length());
    if (length == 0) continue;
    std::vector<float> r(length), v(length), next(length);
    for (int agent = 0; agent < agents; ++agent) {
      for (std::int64_t t = 0; t < length; ++t) {
        r[t] = s.rewards[static_cast<std::size_t>(t * agents + agent)];
        v[t] = host_values.data_ptr<float>()[agent * n + offset + t];
        next[t] = host_next.data_ptr<float>()[agent * n + offset + t];
      }
      const auto a = generalized_advantages(r, v, next, s.terminated, config_.gamma, config_.gae_lambda);
      for (std::int64_t t = 0; t < length; ++t) {
        advantages_host[agent * n + offset + t] = a[t];
        returns_host[agent * n + offset + t] = a[t] + v[t];
      }
    }
    offset += length;
  }
  if (config_.value_normalization) moments_.add(returns_host.data(), returns_host.size());
  torch::Tensor returns = ac::to_tensor(returns_host, {agents, n}, torch::kFloat, device_);
  const torch::Tensor targets =
      config_.value_normalization ? (returns - moments_.mean) / moments_.stddev() : returns;  // what the critic learns
  const torch::Tensor raw_advantages = ac::to_tensor(advantages_host, {agents, n}, torch::kFloat, device_);
  torch::Tensor advantages = raw_advantages;
  if (config_.normalize_advantage && agents * n > 1)
    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8);

  Stats sums;
  int minibatch_updates = 0;
  std::vector<std::int64_t> order(static_cast<std::size_t>(n));
  for (int epoch = 0; epoch < config_.epochs; ++epoch) {
    std::iota(order.begin(), order.end(), 0);
    for (std::size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[minibatch_rng_.uniform_int(i)]);
    const std::int64_t chunks = std::min<std::int64_t>(config_.minibatches, n);
    for (std::int64_t chunk = 0; chunk < chunks; ++chunk) {
      const std::int64_t begin = chunk * n / chunks, end = (chunk + 1) * n / chunks;
      const torch::Tensor index =
          torch::from_blob(order.data() + begin, {end - begin}, torch::kLong).clone().to(device_);
      const torch::Tensor obs_mb = obs.index_select(1, index);
      const torch::Tensor mask_mb = mask.index_select(1, index);
      const torch::Tensor logits = networks_.actor.forward(obs_mb);
      const torch::Tensor log_probabilities =
          nn::masked_log_softmax(logits, mask_mb).gather(2, action.index_select(1, index).unsqueeze(-1)).squeeze(-1);
      const torch::Tensor entropy = nn::masked_entropy(logits, mask_mb);
      const torch::Tensor advantage = advantages.index_select(1, index);
      const torch::Tensor ratio = torch::exp(log_probabilities - old_log_probabilities.index_select(1, index));
      const torch::Tensor surrogate = clipped_surrogate(ratio, advantage, config_.clip);
      const torch::Tensor agent_actor_losses = -surrogate.mean(1) - config_.entropy_coef * entropy.mean(1);  // [M]
      const torch::Tensor predicted = values(obs_mb, central ? state.index_select(0, index) : torch::Tensor());
      const torch::Tensor target = targets.index_select(1, index);
      const auto loss_of = [&](const torch::Tensor& error) {
        return config_.value_loss == ValueLoss::Huber
                   ? torch::huber_loss(error, torch::zeros_like(error), at::Reduction::None, config_.huber_delta)
                   : 0.5 * error.pow(2);
      };
      torch::Tensor value_losses = loss_of(predicted - target);
      if (config_.value_clip > 0) {
        const torch::Tensor old = old_values.index_select(1, index);
        const torch::Tensor clipped = old + torch::clamp(predicted - old, -config_.value_clip, config_.value_clip);
        value_losses = torch::max(value_losses, loss_of(clipped - target));
      }
      const torch::Tensor agent_critic_losses = value_losses.mean(1);  // [M]
      const torch::Tensor actor_loss = agent_actor_losses.sum(), critic_loss = agent_critic_losses.sum();

      const ac::ActorCriticStepScalars step = ac::step_actor_and_critic(
          networks_.actor, networks_.critic, *networks_.actor_optimizer, *networks_.critic_optimizer, actor_loss, critic_loss, agents, config_.grad_clip_norm,
          updates_ + 1, steps_,
          [&](NumericalFault& fault, const torch::Tensor& actor_norms, const torch::Tensor& critic_norms) {
            if (ac::attribute_fault(fault, {{"return", &returns}, {"value", &predicted}, {"policy_logit", &logits}}))
              return true;
            // Finite but huge advantages (a reward near the float range) overflow the
            // rollout-wide standardisation, which then fails for every agent: name the agent
            // whose own advantages are the largest.
            if (!torch::isfinite(advantage).all().item<bool>()) {
              const torch::Tensor largest = raw_advantages.abs().amax(1);  // [M]
              fault.quantity = "advantage";
              fault.agent = static_cast<int>(largest.argmax().item<std::int64_t>());
              fault.values["advantage_abs_max"] = largest.max().item<double>();
              return true;
            }
            return ac::attribute_fault(fault, {{"actor_loss", &agent_actor_losses},
                                               {"critic_loss", &agent_critic_losses},
                                               {"actor_gradient_norm", &actor_norms},
                                               {"critic_gradient_norm", &critic_norms}});
          });
      const double actor_loss_value = step.actor_loss, critic_loss_value = step.critic_loss;
      const double actor_norm = step.actor_grad_norm, critic_norm = step.critic_grad_norm;
      torch::NoGradGuard no_grad;
      sums["actor_loss"] += actor_loss_value / agents;
      sums["critic_loss"] += critic_loss_value / agents;
      sums["entropy"] += entropy.mean().item<double>();
      sums["clip_fraction"] += ((ratio - 1.0).abs() > config_.clip).to(torch::kFloat).mean().item<double>();
      sums["approx_kl"] += (old_log_probabilities.index_select(1, index) - log_probabilities).mean().item<double>();
      sums["actor_grad_norm"] += actor_norm;
      sums["critic_grad_norm"] += critic_norm;
      ++minibatch_updates;
    }
  }
  ++updates_;
  Stats stats;
  for (const auto& [key, value] : sums) stats[key] = value / minibatch_updates;
  last_entropy_ = stats["entropy"];
  stats["value_mean"] = host_values.mean().item<double>();
  stats["return_estimate_mean"] = returns.mean().item<double>();
  stats["rollout_steps"] = static_cast<double>(n);
  clear_rollout();
  return stats;
}

InferenceCost PpoLearner::inference_cost() const { return ac::actor_inference_cost(networks_.actor, spec_.num_agents); }

Stats PpoLearner::diagnostics() const {
  return {{"policy_entropy", last_entropy_}, {"updates", static_cast<double>(updates_)}};
}

namespace {
const char* ppo_name(CriticInput input) { return input == CriticInput::State ? "mappo" : "ippo"; }
}  // namespace

void PpoLearner::save(BinaryWriter& out) const {
  out.write_tag(fmt::format("ppo/{}", ppo_name(config_.critic_input)));
  out.write<std::int32_t>(spec_.num_agents);
  out.write<std::int32_t>(spec_.obs_dim);
  out.write<std::int32_t>(spec_.num_actions);
  out.write<std::int32_t>(critic_input_dim());
  out.write_vector(config_.actor_hidden);
  out.write_vector(config_.critic_hidden);
  out.write<std::int32_t>(config_.num_envs);
  out.write<std::int64_t>(steps_);
  out.write<std::int64_t>(episodes_);
  out.write<std::int64_t>(updates_);
  out.write<double>(last_entropy_);
  write_rng_state(out, minibatch_rng_.state());
  out.write<double>(moments_.count);
  out.write<double>(moments_.mean);
  out.write<double>(moments_.m2);
  out.write_vector(nn::save_module_bytes(*networks_.actor));
  out.write_vector(nn::save_module_bytes(*networks_.critic));
  out.write_vector(nn::save_optimizer_bytes(*networks_.actor_optimizer));
  out.write_vector(nn::save_optimizer_bytes(*networks_.critic_optimizer));
  for (const Stream& s : streams_) {
    out.write_vector(s.observations);
    out.write_vector(s.next_observations);
    out.write_vector(s.states);
    out.write_vector(s.next_states);
    out.write_vector(s.rewards);
    out.write_vector(s.masks);
    out.write_vector(s.terminated);
    out.write_vector(s.actions);
    out.write<std::uint8_t>(s.open ? 1 : 0);
  }
}

void PpoLearner::load(BinaryReader& in) {
  in.expect_tag(fmt::format("ppo/{}", ppo_name(config_.critic_input)));
  const auto agents = in.read<std::int32_t>(), obs_dim = in.read<std::int32_t>(), num_actions = in.read<std::int32_t>();
  const auto critic_inputs = in.read<std::int32_t>();
  if (agents != spec_.num_agents || obs_dim != spec_.obs_dim || num_actions != spec_.num_actions ||
      critic_inputs != critic_input_dim())
    in.fail(fmt::format("checkpoint is for {} agents, obs {}, {} actions, critic input {}; this learner has {}, {}, {}, {}",
                        agents, obs_dim, num_actions, critic_inputs, spec_.num_agents, spec_.obs_dim, spec_.num_actions,
                        critic_input_dim()));
  if (in.read_vector<int>() != config_.actor_hidden) in.fail("checkpoint has other actor hidden widths");
  if (in.read_vector<int>() != config_.critic_hidden) in.fail("checkpoint has other critic hidden widths");
  if (in.read<std::int32_t>() != config_.num_envs) in.fail("checkpoint collected from another number of environments (num_envs)");
  steps_ = in.read<std::int64_t>();
  episodes_ = in.read<std::int64_t>();
  updates_ = in.read<std::int64_t>();
  last_entropy_ = in.read<double>();
  minibatch_rng_.set_state(read_rng_state(in));
  moments_.count = in.read<double>();
  moments_.mean = in.read<double>();
  moments_.m2 = in.read<double>();
  nn::load_module_bytes(*networks_.actor, in.read_vector<std::uint8_t>());
  nn::load_module_bytes(*networks_.critic, in.read_vector<std::uint8_t>());
  nn::load_optimizer_bytes(*networks_.actor_optimizer, in.read_vector<std::uint8_t>());
  nn::load_optimizer_bytes(*networks_.critic_optimizer, in.read_vector<std::uint8_t>());
  for (Stream& s : streams_) {
    s.observations = in.read_vector<float>();
    s.next_observations = in.read_vector<float>();
    s.states = in.read_vector<float>();
    s.next_states = in.read_vector<float>();
    s.rewards = in.read_vector<float>();
    s.masks = in.read_vector<std::uint8_t>();
    s.terminated = in.read_vector<std::uint8_t>();
    s.actions = in.read_vector<std::int32_t>();
    s.open = in.read<std::uint8_t>() != 0;
  }
}

std::unique_ptr<Learner> make_ppo_learner(const EnvSpec& spec, const PpoConfig& config, const LearnerContext& context) {
  return std::make_unique<PpoLearner>(spec, config, context);
}

namespace {

AlgorithmInfo ppo_info(CriticInput input) {
  AlgorithmInfo info;
  info.name = ppo_name(input);
  info.description = input == CriticInput::State
                         ? "MAPPO: PPO with masked-softmax actors and a centralised critic of the global state, rollouts "
                           "from num_envs environment copies"
                         : "IPPO: PPO with a masked-softmax actor and a critic of its own observation per agent, "
                           "rollouts from num_envs environment copies";
  info.params = input == CriticInput::State ? mappo_schema() : ippo_schema();
  info.make = [input](const EnvSpec& spec, const config::Params& params, const LearnerContext& context) {
    return make_ppo_learner(spec, PpoConfig::from_params(params, input), context);
  };
  return info;
}

AlgorithmInfo ippo_info() { return ppo_info(CriticInput::Observation); }
AlgorithmInfo mappo_info() { return ppo_info(CriticInput::State); }

}  // namespace

MARL_REGISTER_ALGORITHM(ippo_info);
MARL_REGISTER_ALGORITHM(mappo_info);

}  // namespace marl::algorithms
