#include "algorithms/maddpg/maddpg_learner.h"

#include <array>

#include <fmt/format.h>

#include <cmath>

#include "algorithms/actor_critic/actor_critic_step.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"

namespace marl::algorithms {
namespace {

// A mask row with no legal action (only after a terminal state, where the value is multiplied
// by 0) becomes all-legal so that argmax and softmax stay defined.
torch::Tensor usable_mask(const torch::Tensor& mask) {
  const torch::Tensor legal = mask.to(torch::kBool);
  return torch::logical_or(legal, legal.any(-1, true).logical_not());
}

torch::Tensor one_hot(const torch::Tensor& indices, int classes) {
  return torch::one_hot(indices.to(torch::kLong), classes).to(torch::kFloat);
}

}  // namespace

torch::Tensor gumbel_noise(Rng& rng, torch::IntArrayRef shape, const torch::Device& device) {
  std::int64_t count = 1;
  for (auto extent : shape) count *= extent;
  std::vector<float> values(static_cast<std::size_t>(count));
  for (auto& value : values) {
    double u = rng.uniform();
    if (u <= 0.0) u = 0x1.0p-53;
    value = static_cast<float>(-std::log(-std::log(u)));
  }
  return ac::to_tensor(values, shape, torch::kFloat, device);
}

torch::Tensor gumbel_softmax_st(const torch::Tensor& logits, const torch::Tensor& mask, const torch::Tensor& noise,
                                double temperature) {
  const torch::Tensor perturbed = logits + noise;
  const torch::Tensor soft = nn::masked_softmax(perturbed / temperature, mask);
  const torch::Tensor hard = one_hot(nn::masked_argmax(perturbed.detach(), mask), static_cast<int>(logits.size(-1)));
  return (hard - soft).detach() + soft;
}

torch::Tensor global_critic_input(const torch::Tensor& observations, const torch::Tensor& state) {
  if (state.defined() && state.numel() > 0) return state;
  const auto batch = observations.size(1);
  return observations.transpose(0, 1).reshape({batch, -1});
}

torch::Tensor critic_input(const torch::Tensor& global, const torch::Tensor& joint_actions) {
  const auto batch = joint_actions.size(1);
  return torch::cat({global, joint_actions.transpose(0, 1).reshape({batch, -1})}, -1);
}

torch::Tensor critic_inputs_with_own_actions(const torch::Tensor& global, const torch::Tensor& joint_actions,
                                             const torch::Tensor& own_actions) {
  const auto agents = joint_actions.size(0), batch = joint_actions.size(1);
  // select[m, j] = 1 where member m's own action goes in slot j.
  const torch::Tensor select = torch::eye(agents, joint_actions.options()).view({agents, agents, 1, 1});
  const torch::Tensor combined =
      select * own_actions.unsqueeze(0) + (1 - select) * joint_actions.unsqueeze(0);  // [M, N, B, A]
  const torch::Tensor actions = combined.permute({0, 2, 1, 3}).reshape({agents, batch, -1});
  return torch::cat({global.unsqueeze(0).expand({agents, batch, global.size(-1)}), actions}, -1);
}

MaddpgLearner::MaddpgLearner(const EnvSpec& spec, MaddpgConfig config, const LearnerContext& context)
    : spec_(spec),
      config_(std::move(config)),
      device_(nn::resolve_device(config_.device)),
      // The critic values the global state and every agent's action (one-hot, side by side).
      networks_(ac::make_actor_critic(config_, spec_,
                                      {.members = spec_.num_agents,
                                       .actor_input_dim = spec_.obs_dim,
                                       .num_actions = spec_.num_actions,
                                       .critic_input_dim = global_dim() + spec_.num_agents * spec_.num_actions},
                                      context.seed, device_, /*with_targets=*/true)),
      buffer_(ReplayStorage(static_cast<std::size_t>(config_.capacity), spec)),
      sample_rng_(derive_seed(context.seed, 2)) {}

int MaddpgLearner::global_dim() const {
  return global_state_size(spec_);
}

double MaddpgLearner::epsilon() const { return config_.epsilon.value(static_cast<double>(episodes_)); }

void MaddpgLearner::act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) {
  const int agents = spec_.num_agents, num_actions = spec_.num_actions;
  torch::NoGradGuard no_grad;
  const auto observations =
      torch::from_blob(const_cast<float*>(view.observations.data()), {agents, 1, spec_.obs_dim}).to(device_);
  const torch::Tensor logits = networks_.actor.forward(observations).to(torch::kCPU).contiguous();
  const float* values = logits.data_ptr<float>();
  ac::check_finite_logits(values, agents, num_actions, view, mode, steps_);
  const double eps = mode == ActMode::Explore ? epsilon() : 0.0;
  std::vector<int> legal;
  for (int agent = 0; agent < agents; ++agent) {
    const std::uint8_t* mask = view.mask(agent).data();
    const float* row = values + static_cast<std::size_t>(agent) * num_actions;
    if (eps > 0.0 && rng.uniform() < eps) {
      legal.clear();
      for (int a = 0; a < num_actions; ++a)
        if (mask[a]) legal.push_back(a);
      if (legal.empty()) throw Error(fmt::format("{}: agent {} has no legal action at step {}", spec_.name, agent, view.step));
      actions[agent] = legal[rng.uniform_int(legal.size())];
      continue;
    }
    int best = -1;
    double best_value = -INFINITY;
    for (int a = 0; a < num_actions; ++a) {
      if (!mask[a]) continue;
      double value = row[a];
      if (mode == ActMode::Explore) {
        double u = rng.uniform();
        if (u <= 0.0) u = 0x1.0p-53;
        value -= std::log(-std::log(u));  // Gumbel-max: a draw from the masked softmax
      }
      if (best < 0 || value > best_value) best = a, best_value = value;
    }
    if (best < 0) throw Error(fmt::format("{}: agent {} has no legal action at step {}", spec_.name, agent, view.step));
    actions[agent] = best;
  }
}

void MaddpgLearner::observe(const TransitionView& transition) {
  check_transition_finite(transition, steps_ + 1);
  buffer_.add(transition);
  ++steps_;
}

int MaddpgLearner::updates_due() {
  if (buffer_.size() < static_cast<std::size_t>(config_.warmup_transitions)) return 0;
  return steps_ % config_.train_every == 0 ? config_.updates_per_step : 0;
}

Stats MaddpgLearner::update() {
  const int agents = spec_.num_agents, num_actions = spec_.num_actions;
  const int batch = config_.batch_size;
  buffer_.sample(static_cast<std::size_t>(batch), sample_rng_, BatchLayout::kAgentMajor, indices_, batch_);
  const torch::Tensor observations = ac::to_tensor(batch_.observations, {agents, batch, spec_.obs_dim}, torch::kFloat, device_);
  const torch::Tensor next_observations =
      ac::to_tensor(batch_.next_observations, {agents, batch, spec_.obs_dim}, torch::kFloat, device_);
  const torch::Tensor masks = ac::to_tensor(batch_.masks, {agents, batch, num_actions}, torch::kUInt8, device_);
  const torch::Tensor next_masks = ac::to_tensor(batch_.next_masks, {agents, batch, num_actions}, torch::kUInt8, device_);
  const torch::Tensor actions = one_hot(ac::to_tensor(batch_.actions, {agents, batch}, torch::kInt, device_), num_actions);
  const torch::Tensor rewards = ac::to_tensor(batch_.rewards, {agents, batch}, torch::kFloat, device_);
  const torch::Tensor terminated = ac::to_tensor(batch_.terminated, {1, batch}, torch::kFloat, device_);
  torch::Tensor state, next_state;
  if (spec_.state_dim > 0) {
    state = ac::to_tensor(batch_.state, {batch, spec_.state_dim}, torch::kFloat, device_);
    next_state = ac::to_tensor(batch_.next_state, {batch, spec_.state_dim}, torch::kFloat, device_);
  }
  const torch::Tensor global = global_critic_input(observations, state);
  const torch::Tensor next_global = global_critic_input(next_observations, next_state);

  // Critics.
  torch::Tensor targets;
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor next_logits = networks_.target_actor.forward(next_observations);
    const torch::Tensor mask = usable_mask(next_masks);
    const torch::Tensor next_actions =
        config_.target_sample
            ? gumbel_softmax_st(next_logits, mask, gumbel_noise(sample_rng_, next_logits.sizes(), device_),
                                config_.temperature)
            : one_hot(nn::masked_argmax(next_logits, mask), num_actions);
    const torch::Tensor next_q = networks_.target_critic->forward(critic_input(next_global, next_actions)).squeeze(-1);  // [N, B]
    targets = rewards + config_.gamma * (1.0 - terminated) * next_q;
  }
  const torch::Tensor q = networks_.critic->forward(critic_input(global, actions)).squeeze(-1);  // [N, B]
  const torch::Tensor critic_loss = (targets - q).pow(2).mean(1).sum();
  networks_.critic_optimizer->zero_grad();
  critic_loss.backward();
  const torch::Tensor critic_norms = ac::member_gradient_norms(networks_.critic);
  // Numerical guard, before the critics' step: the loss carries every Q-value and target of
  // the batch, the norms are the ones clipping uses; both scalars are read for the statistics.
  const double critic_loss_value = critic_loss.item<double>();
  const double critic_norm_mean = critic_norms.mean().item<double>();
  if (!std::isfinite(critic_loss_value) || !std::isfinite(critic_norm_mean)) {
    NumericalFault fault = ac::update_fault(updates_ + 1, steps_);
    fault.values = {{"critic_loss", critic_loss_value / agents}, {"critic_grad_norm", critic_norm_mean}};
    const torch::Tensor agent_losses = (targets - q).pow(2).mean(1);
    if (!ac::attribute_fault(fault, {{"bootstrap_target", &targets},
                                     {"q_value", &q},
                                     {"critic_loss", &agent_losses},
                                     {"critic_gradient_norm", &critic_norms}}))
      fault.quantity = "critic_loss";
    throw NumericalError(fault);
  }
  if (config_.grad_clip_norm > 0) ac::clip_member_gradients(networks_.critic, critic_norms, config_.grad_clip_norm);
  networks_.critic_optimizer->step();

  // Actors: each through its own critic, the other agents' actions from the replay. The
  // critics' weights need no gradient here (the backward pass then skips their weight grads).
  for (auto& parameter : networks_.critic->parameters()) parameter.set_requires_grad(false);
  const torch::Tensor logits = networks_.actor.forward(observations);
  const torch::Tensor own = gumbel_softmax_st(logits, masks, gumbel_noise(sample_rng_, logits.sizes(), device_),
                                              config_.temperature);
  const torch::Tensor q_policy =
      networks_.critic->forward(critic_inputs_with_own_actions(global, actions, own)).squeeze(-1);  // [N, B]
  const torch::Tensor actor_loss =
      -q_policy.mean(1).sum() + config_.logit_regularization * logits.pow(2).mean({1, 2}).sum();
  networks_.actor_optimizer->zero_grad();
  actor_loss.backward();
  for (auto& parameter : networks_.critic->parameters()) parameter.set_requires_grad(true);
  const torch::Tensor actor_norms = ac::member_gradient_norms(networks_.actor);
  const double actor_loss_value = actor_loss.item<double>();
  const double actor_norm_mean = actor_norms.mean().item<double>();
  if (!std::isfinite(actor_loss_value) || !std::isfinite(actor_norm_mean)) {
    NumericalFault fault = ac::update_fault(updates_ + 1, steps_);
    fault.values = {{"actor_loss", actor_loss_value / agents}, {"actor_grad_norm", actor_norm_mean}};
    const torch::Tensor agent_losses =
        -q_policy.mean(1) + config_.logit_regularization * logits.pow(2).mean({1, 2});
    if (!ac::attribute_fault(fault, {{"policy_logit", &logits},
                                     {"policy_q_value", &q_policy},
                                     {"actor_loss", &agent_losses},
                                     {"actor_gradient_norm", &actor_norms}}))
      fault.quantity = "actor_loss";
    throw NumericalError(fault);
  }
  if (config_.grad_clip_norm > 0) ac::clip_member_gradients(networks_.actor, actor_norms, config_.grad_clip_norm);
  networks_.actor_optimizer->step();

  nn::soft_update(*networks_.target_actor, *networks_.actor, config_.tau);
  nn::soft_update(*networks_.target_critic, *networks_.critic, config_.tau);
  ++updates_;
  return {{"critic_loss", critic_loss_value / agents},
          {"actor_loss", actor_loss_value / agents},
          {"q_mean", q.detach().mean().item<double>()},
          {"actor_grad_norm", actor_norm_mean},
          {"critic_grad_norm", critic_norm_mean}};
}

InferenceCost MaddpgLearner::inference_cost() const { return ac::actor_inference_cost(networks_.actor, spec_.num_agents); }

Stats MaddpgLearner::end_episode() {
  ++episodes_;
  return {};
}

Stats MaddpgLearner::diagnostics() const {
  return {{"epsilon", epsilon()}, {"replay_size", static_cast<double>(buffer_.size())}};
}

void MaddpgLearner::save(BinaryWriter& out) const {
  out.write_tag("maddpg");
  out.write<std::int32_t>(spec_.num_agents);
  out.write<std::int32_t>(spec_.obs_dim);
  out.write<std::int32_t>(spec_.num_actions);
  out.write<std::int32_t>(spec_.state_dim);
  out.write_vector(config_.actor_hidden);
  out.write_vector(config_.critic_hidden);
  out.write<std::int64_t>(steps_);
  out.write<std::int64_t>(episodes_);
  out.write<std::int64_t>(updates_);
  write_rng_state(out, sample_rng_.state());
  for (const torch::nn::Module* net : networks())
    out.write_vector(nn::save_module_bytes(*net));
  out.write_vector(nn::save_optimizer_bytes(*networks_.actor_optimizer));
  out.write_vector(nn::save_optimizer_bytes(*networks_.critic_optimizer));
  buffer_.save(out);
}

std::array<torch::nn::Module*, 4> MaddpgLearner::networks() const {
  return {&*networks_.actor, &*networks_.target_actor, networks_.critic.ptr().get(), networks_.target_critic.ptr().get()};
}

void MaddpgLearner::load(BinaryReader& in) {
  in.expect_tag("maddpg");
  const auto agents = in.read<std::int32_t>(), obs_dim = in.read<std::int32_t>(), num_actions = in.read<std::int32_t>(),
             state_dim = in.read<std::int32_t>();
  if (agents != spec_.num_agents || obs_dim != spec_.obs_dim || num_actions != spec_.num_actions ||
      state_dim != spec_.state_dim)
    in.fail(fmt::format("checkpoint is for {} agents, obs {}, {} actions, state {}; this learner has {}, {}, {}, {}",
                        agents, obs_dim, num_actions, state_dim, spec_.num_agents, spec_.obs_dim, spec_.num_actions,
                        spec_.state_dim));
  if (in.read_vector<int>() != config_.actor_hidden) in.fail("checkpoint has other actor hidden widths");
  if (in.read_vector<int>() != config_.critic_hidden) in.fail("checkpoint has other critic hidden widths");
  steps_ = in.read<std::int64_t>();
  episodes_ = in.read<std::int64_t>();
  updates_ = in.read<std::int64_t>();
  sample_rng_.set_state(read_rng_state(in));
  for (torch::nn::Module* net : networks()) nn::load_module_bytes(*net, in.read_vector<std::uint8_t>());
  nn::load_optimizer_bytes(*networks_.actor_optimizer, in.read_vector<std::uint8_t>());
  nn::load_optimizer_bytes(*networks_.critic_optimizer, in.read_vector<std::uint8_t>());
  buffer_.load(in);
}

std::unique_ptr<Learner> make_maddpg_learner(const EnvSpec& spec, const MaddpgConfig& config,
                                             const LearnerContext& context) {
  return std::make_unique<MaddpgLearner>(spec, config, context);
}

namespace {

AlgorithmInfo maddpg_info() {
  AlgorithmInfo info;
  info.name = "maddpg";
  info.description =
      "MADDPG with straight-through Gumbel-Softmax for masked discrete actions: local actors, centralised critics";
  info.params = maddpg_schema();
  info.make = [](const EnvSpec& spec, const config::Params& params, const LearnerContext& context) {
    return make_maddpg_learner(spec, MaddpgConfig::from_params(params), context);
  };
  return info;
}

}  // namespace

MARL_REGISTER_ALGORITHM(maddpg_info);

}  // namespace marl::algorithms
