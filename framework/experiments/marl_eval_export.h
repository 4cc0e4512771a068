#pragma once
// Export of a sweep's evaluations in the JSON layout of the marl-eval tools (Gorsane et al.,
// 2022, "Towards a Standardised Performance Evaluation Protocol for Cooperative MARL"):
//
//   { env: { task: { algorithm: { "run_<seed>": {
//       "step_<k>": { "step_count": episodes, "return": [per evaluation episode], <metric>: [...] },
//       "absolute_metrics": { <metric>: [the best policy's re-evaluation episodes] } } } } }
//
// env is the scenario and each evaluation of a run one "step_<k>". The algorithm is the
// learner's name ("dqn"), or the base config's stem where the sweep's base configs are other
// methods (they differ outside [scenario], grid keys aside: proposed_cpu against random), then
// the run's values of the grid's algo.* keys ("dqn,algo.learning_rate=0.001"; a grid over
// algo.name gives one algorithm per learner). The task is the run's other grid values but the
// seed ("scenario.users.count=20"), after the base config's stem where the base configs differ
// in [scenario] alone (climbing and penalty); "default" when there are none. A per-step
// series of the scenario (uavbs: served_cumulative) becomes one metric per slot,
// "<series>_slot_<k>" (k = 1 .. horizon; an episode that ended keeps its final value), in every
// step and in absolute_metrics, so each metric stays a list over evaluation episodes.

#include <filesystem>

#include "framework/experiments/sweep.h"

namespace marl {

// Writes <sweep>/marl_eval.json atomically; returns the number of runs exported.
int write_marl_eval_json(const Sweep& sweep);

}  // namespace marl
