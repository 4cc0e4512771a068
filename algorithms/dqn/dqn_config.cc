#include "algorithms/dqn/dqn_config.h"

namespace marl::algorithms {

const config::Schema& dqn_schema() {
  using namespace config;
  static const Schema schema = {
      param_string("target", "double", "bootstrap target: \"dqn\" (eq. 34, max of the target network) or "
                                       "\"double\" (eq. 35, online argmax evaluated by the target network)")
          .one_of({"dqn", "double"}),
      param_string("replay.kind", "prioritized", "replay sampling: uniform, or proportional prioritized (PER)")
          .one_of({"uniform", "prioritized"}),
      param_int("replay.capacity", 50000, "transitions kept (Table V: 50,000)").at_least(1),
      param_int("replay.warmup", 1000, "transitions stored before the first update (Table V: 1,000)").at_least(1),
      param_string("replay.priority", "per_agent",
                   "PER priorities: one per agent (\"per_agent\"), or one per transition from the agents' TD "
                   "errors (\"max\", \"mean\")")
          .one_of({"per_agent", "max", "mean"}),
      param_real("replay.alpha", 0.6, "PER priority exponent (Table V: 0.6)").range(0, 10),
      param_real("replay.beta_start", 0.4, "PER importance-sampling exponent at the start (Table V: 0.4)").range(0, 1),
      param_real("replay.beta_end", 1.0, "PER beta at the end of training (annealed linearly over episodes)").range(0, 1),
      param_real("replay.priority_epsilon", 1e-6, "added to |TD error| so that no priority is zero").above(0),
      param_int_list("network.hidden", {1024, 1024, 1024, 1024}, "hidden layer widths (Section V-A: 4 x 1024)")
          .at_least(1),
      param_string("network.activation", "relu", "hidden activation").one_of({"relu", "tanh", "elu", "leaky_relu"}),
      param_bool("network.share_parameters", false,
                 "one network for all agents with a one-hot agent id input (default: one network per agent, theta_m)"),
      param_real("learning_rate", 1e-4, "Adam learning rate (Table V: 0.0001)").above(0).at_most(1),
      param_real("gamma", 0.99, "discount factor (Table V: 0.99)").range(0, 1),
      param_int("batch_size", 256, "minibatch per agent (Table V: 256)").range(1, 1 << 20),
      param_int("train_every", 1, "environment steps between update rounds").at_least(1),
      param_int("updates_per_step", 1, "gradient steps per update round").range(1, 1000),
      param_string("loss", "mse", "TD loss, weighted by the importance weights (the paper's is squared error)")
          .one_of({"mse", "huber"}),
      param_real("huber_delta", 1.0, "Huber loss threshold").above(0),
      param_real("grad_clip_norm", 10.0, "clip each agent's gradient to this L2 norm (0: no clipping)").at_least(0),
      param_string("target_update", "soft", "target network update: soft (tau every update) or hard copies")
          .one_of({"soft", "hard"}),
      param_real("tau", 0.01, "soft update factor (Section V-A: 0.01)").above(0).at_most(1),
      param_int("hard_update_every", 1000, "updates between hard target copies").at_least(1),
      param_string("epsilon.schedule", "linear_rate",
                   "epsilon decay: linear_rate (start - decay * t), exponential (start * decay^t), linear "
                   "(start to end over duration)")
          .one_of({"linear_rate", "exponential", "linear"}),
      param_string("epsilon.unit", "episode", "what t counts in the epsilon schedule (spec ambiguity 8: episodes)")
          .one_of({"episode", "step"}),
      param_real("epsilon.start", 0.7, "initial exploration rate (Section V-A: 0.7)").range(0, 1),
      param_real("epsilon.end", 0.01, "final exploration rate").range(0, 1),
      param_real("epsilon.decay", 0.00035, "decrement (linear_rate) or factor (exponential) per unit").at_least(0),
      param_real("epsilon.duration", 1000, "units from start to end (linear)").above(0),
      param_string("device", "cpu", "where tensors live: cpu, cuda (needs a CUDA build of libtorch), auto")
          .one_of({"cpu", "cuda", "auto"}),
  };
  return schema;
}

DqnConfig DqnConfig::from_params(const config::Params& p) {
  DqnConfig c;
  c.target = p.get_string("target") == "dqn" ? TargetRuleKind::Dqn : TargetRuleKind::Double;
  c.replay = p.get_string("replay.kind") == "uniform" ? ReplayKind::Uniform : ReplayKind::Prioritized;
  c.capacity = static_cast<int>(p.get_int("replay.capacity"));
  c.warmup_transitions = static_cast<int>(p.get_int("replay.warmup"));
  c.per.mode = parse_priority_mode(p.get_string("replay.priority"));
  c.per.alpha = p.get_real("replay.alpha");
  c.per.epsilon = p.get_real("replay.priority_epsilon");
  c.beta_start = p.get_real("replay.beta_start");
  c.beta_end = p.get_real("replay.beta_end");
  c.hidden.clear();
  for (auto width : p.get_int_list("network.hidden")) c.hidden.push_back(static_cast<int>(width));
  c.activation = nn::parse_activation(p.get_string("network.activation"));
  c.share_parameters = p.get_bool("network.share_parameters");
  c.learning_rate = p.get_real("learning_rate");
  c.gamma = p.get_real("gamma");
  c.batch_size = static_cast<int>(p.get_int("batch_size"));
  c.train_every = static_cast<int>(p.get_int("train_every"));
  c.updates_per_step = static_cast<int>(p.get_int("updates_per_step"));
  c.loss = p.get_string("loss") == "huber" ? LossKind::Huber : LossKind::Mse;
  c.huber_delta = p.get_real("huber_delta");
  c.grad_clip_norm = p.get_real("grad_clip_norm");
  c.soft_target_update = p.get_string("target_update") == "soft";
  c.tau = p.get_real("tau");
  c.hard_update_every = static_cast<int>(p.get_int("hard_update_every"));
  const std::string& schedule = p.get_string("epsilon.schedule");
  c.epsilon.kind = schedule == "linear" ? Schedule::Kind::Linear
                   : schedule == "exponential" ? Schedule::Kind::Exponential
                                               : Schedule::Kind::LinearRate;
  c.epsilon.start = p.get_real("epsilon.start");
  c.epsilon.end = p.get_real("epsilon.end");
  c.epsilon.rate = p.get_real("epsilon.decay");
  c.epsilon.duration = p.get_real("epsilon.duration");
  if (c.epsilon.kind == Schedule::Kind::Exponential && c.epsilon.rate > 1.0)
    p.fail("epsilon.decay", "an exponential decay factor must be in [0, 1]");
  c.epsilon_unit = p.get_string("epsilon.unit") == "step" ? ScheduleUnit::Step : ScheduleUnit::Episode;
  if (c.warmup_transitions > c.capacity) p.fail("replay.warmup", "must not exceed replay.capacity");
  c.device = p.get_string("device");
  return c;
}

}  // namespace marl::algorithms
