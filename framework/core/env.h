#pragma once
// The environment interface: a parallel multi-agent API (as PettingZoo's parallel API). All
// agents act at once; one joint step returns every agent's observation, action mask and reward.
// Masks are how structured action spaces (the dual movement/association space of uavbs) reach
// every algorithm without the algorithm knowing the scenario.

#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace marl {

// One named slice of the observation vector, for documentation and for `marl list`.
struct ObservationField {
  std::string name;
  int offset = 0;
  int length = 1;
  std::string description;
};

// One feature of every entity of an EntitySet: entity slot i's value is observation entry
// offset + i * stride.
struct EntityFeature {
  std::string name;
  int offset = 0;
  int stride = 1;
};

// A set of like entities inside each agent's observation (the users of uavbs, the tasks of
// task_allocation), so that a network can encode every entity with the same weights and give each
// entity-addressed action the value of the entity it addresses (framework/nn/entity_network.h).
// The declaration is data only: the observation's layout does not change. Observation entries
// that no feature of any slot claims are the agent's own features.
struct EntitySet {
  std::string name;   // what the entities are, plural ("users")
  int max_count = 0;  // slots per agent, padding included
  std::vector<EntityFeature> features;
  // Index into `features` of a presence bit: slot i holds an entity when that feature is nonzero,
  // and a slot without one (padding) changes no output but its own action's. -1: no presence
  // bit; a slot whose features are all zero is treated as empty.
  int presence_feature = -1;
  // Action first_action + i addresses entity slot i (the others are fixed actions); -1: no
  // action addresses an entity.
  int first_action = -1;

  int feature_count() const { return static_cast<int>(features.size()); }
  // The observation entry of feature f of slot i.
  int observation_index(int slot, int feature) const {
    const EntityFeature& f = features[static_cast<std::size_t>(feature)];
    return f.offset + slot * f.stride;
  }
  bool addresses_actions() const { return first_action >= 0; }
};

struct EnvSpec {
  std::string name;
  int num_agents = 1;
  int obs_dim = 1;       // per agent
  int num_actions = 1;   // per agent (discrete; the mask says which are legal)
  int state_dim = 0;     // global state for centralised critics (0: none beyond the observations)
  int horizon = 1;       // the episode is truncated after this many steps
  // False when reset(seed) gives the same episode for every seed (a deterministic game);
  // check-env then skips its "different seeds differ" check and says so.
  bool seed_dependent = true;
  // How greedy evaluation episodes relate to training in this scenario, in words: summary.json
  // "evaluation"."description" (empty: the trainer's generic description of seed_dependent).
  std::string evaluation_protocol;
  std::vector<ObservationField> observation_fields;
  std::vector<std::string> action_names;  // optional, num_actions entries
  // The entities in each agent's observation, when the scenario declares them (EntitySet).
  std::optional<EntitySet> entities;

  std::size_t observation_size() const { return static_cast<std::size_t>(num_agents) * obs_dim; }
  std::size_t mask_size() const { return static_cast<std::size_t>(num_agents) * num_actions; }
};

// A view of the environment's buffers after reset or step; valid until the next call on the
// environment. Agent a's observation is observations[a*obs_dim .. (a+1)*obs_dim), its mask
// action_masks[a*num_actions ..), 1 meaning legal.
struct StepView {
  std::span<const float> observations;
  std::span<const std::uint8_t> action_masks;
  std::span<const float> rewards;  // zero after reset
  std::span<const float> state;    // empty when spec.state_dim == 0
  bool terminated = false;         // the episode reached a terminal state (no bootstrap)
  bool truncated = false;          // the horizon cut the episode (bootstrap from next state)
  int step = 0;                    // steps taken so far in this episode

  // Agent a's observation and mask. The agent count is rewards.size(): the contract gives one
  // reward per agent, zero after reset (check_environment checks it); a view without rewards,
  // or whose buffers do not split evenly among them, is refused rather than misread.
  std::span<const float> observation(int agent) const { return row(observations, agent, "observation"); }
  std::span<const std::uint8_t> mask(int agent) const { return row(action_masks, agent, "mask"); }

 private:
  template <typename T>
  std::span<const T> row(std::span<const T> all, int agent, const char* what) const {
    const std::size_t agents = rewards.size();
    if (agents == 0 || all.size() % agents != 0 || agent < 0 || static_cast<std::size_t>(agent) >= agents)
      throw std::invalid_argument(std::string("StepView::") + what + "(" + std::to_string(agent) + "): the view holds " +
                                  std::to_string(agents) + " rewards (one per agent) for " + std::to_string(all.size()) +
                                  " entries");
    const std::size_t width = all.size() / agents;
    return all.subspan(static_cast<std::size_t>(agent) * width, width);
  }
};

// The buffers behind a scenario's StepView, sized from its spec: one observation row and one
// mask row per agent, one reward per agent and the global state (state_dim entries). The
// environment writes them; view() hands them out until its next reset() or step().
struct StepBuffers {
  std::vector<float> observations;  // num_agents * obs_dim
  std::vector<std::uint8_t> masks;  // num_agents * num_actions
  std::vector<float> rewards;       // num_agents
  std::vector<float> state;         // state_dim (empty: none)

  // Sizes every buffer for `spec`, zero-filled.
  void resize(const EnvSpec& spec) {
    obs_dim_ = static_cast<std::size_t>(spec.obs_dim);
    num_actions_ = static_cast<std::size_t>(spec.num_actions);
    observations.assign(spec.observation_size(), 0.0f);
    masks.assign(spec.mask_size(), 0);
    rewards.assign(static_cast<std::size_t>(spec.num_agents), 0.0f);
    state.assign(static_cast<std::size_t>(spec.state_dim), 0.0f);
  }
  std::span<float> observation(int agent) {
    return std::span<float>(observations).subspan(static_cast<std::size_t>(agent) * obs_dim_, obs_dim_);
  }
  std::span<std::uint8_t> mask(int agent) {
    return std::span<std::uint8_t>(masks).subspan(static_cast<std::size_t>(agent) * num_actions_, num_actions_);
  }
  StepView view(int step, bool terminated, bool truncated) const {
    StepView view;
    view.observations = observations;
    view.action_masks = masks;
    view.rewards = rewards;
    view.state = state;
    view.terminated = terminated;
    view.truncated = truncated;
    view.step = step;
    return view;
  }

 private:
  std::size_t obs_dim_ = 0, num_actions_ = 0;
};

// The metrics of one episode (so far): scalars go to CSV files and summaries, series (one value
// per step, such as the cumulative number of users served) to the evaluation outputs.
struct EpisodeMetrics {
  std::map<std::string, double> scalars;
  std::map<std::string, std::vector<double>> series;
};

class MultiAgentEnv {
 public:
  virtual ~MultiAgentEnv() = default;
  virtual const EnvSpec& spec() const = 0;
  // Starts an episode. The same seed always gives the same episode.
  virtual StepView reset(std::uint64_t seed) = 0;
  // Applies one joint action (num_agents entries). Throws IllegalActionError, naming the step and
  // the agent, for an index outside [0, num_actions) or an action the current mask forbids.
  virtual StepView step(std::span<const int> actions) = 0;
  // Metrics of the current episode so far.
  virtual EpisodeMetrics metrics() const = 0;
  // Optional trace for figures and debugging: one JSON object (as text) describing the state
  // after the latest reset() or step(), such as positions and the decoded joint action. The
  // trainer writes the records of one evaluation episode to <run>/eval_trace.json. "" (the
  // default): the scenario writes no trace.
  virtual std::string trace_record_json() const { return {}; }
};

// One joint transition, as the trainer hands it to a learner: the step from `observations` to
// `next_observations` under `actions`.
struct TransitionView {
  std::span<const float> observations;        // num_agents * obs_dim
  std::span<const std::uint8_t> masks;        // num_agents * num_actions
  std::span<const float> state;               // state_dim (may be empty)
  std::span<const int> actions;               // num_agents
  std::span<const float> rewards;             // num_agents
  std::span<const float> next_observations;   // num_agents * obs_dim
  std::span<const std::uint8_t> next_masks;   // num_agents * num_actions
  std::span<const float> next_state;          // state_dim (may be empty)
  bool terminated = false;
  bool truncated = false;
  // Which environment copy it came from: 0, or 0..K-1 when the trainer steps the K copies a
  // learner asks for (Learner::parallel_envs) in lockstep. On-policy learners keep each copy's
  // transitions as a trajectory of its own; replay learners may ignore it.
  int stream = 0;
};

// The global state a centralised reader sees (QMIX's mixer, the critics of MAPPO and MADDPG,
// the Python ParallelEnv's state()): the scenario's own, or, for a scenario without one
// (state_dim 0), its agents' observations side by side.
inline int global_state_size(const EnvSpec& spec) {
  return spec.state_dim > 0 ? spec.state_dim : static_cast<int>(spec.observation_size());
}
inline std::span<const float> global_state(const EnvSpec& spec, const StepView& view) {
  return spec.state_dim > 0 ? view.state : view.observations;
}
inline std::span<const float> global_state(const EnvSpec& spec, const TransitionView& transition) {
  return spec.state_dim > 0 ? transition.state : transition.observations;
}
inline std::span<const float> next_global_state(const EnvSpec& spec, const TransitionView& transition) {
  return spec.state_dim > 0 ? transition.next_state : transition.next_observations;
}

// What is wrong with `spec.entities` (empty when it is consistent or absent): a feature entry
// outside the observation, two slots' features on one entry, entity actions outside the
// action range, a presence feature that is not one of the features. Each text names the set,
// the feature and the slot.
std::vector<std::string> entity_set_problems(const EnvSpec& spec);
// The observation entries no entity feature claims, ascending: every entry when the spec
// declares no entities.
std::vector<int> own_feature_indices(const EnvSpec& spec);
// Whether entity slot `slot` of one agent's observation holds an entity (EntitySet::presence_feature).
bool entity_present(const EntitySet& set, std::span<const float> observation, int slot);

// Checks a joint action against the mask of the current step; throws IllegalActionError naming
// the step and agent. Scenarios call this at the start of step().
void check_joint_action(const EnvSpec& spec, std::span<const std::uint8_t> masks,
                        std::span<const int> actions, int step);

}  // namespace marl
