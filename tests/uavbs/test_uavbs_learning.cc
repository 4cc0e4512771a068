// The main job's preset learns (and on the native backend, in a population): proposed_cpu
// (configs/uavbs/proposed_cpu.toml) trained on a fixed seed at N = 20 and -4.4 dB serves every
// user in its final greedy evaluation, within the paper's 9 slots (Fig. 10, N = 20); and the
// entity preset (general_cpu.toml) serves layouts it never saw.

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "framework/core/io.h"
#include "framework/core/registry.h"
#include "framework/train/episode.h"
#include "framework/train/population.h"
#include "framework/train/run_folder.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

TEST(UavbsLearning, ProposedCpuServesEveryUserAtN20) {
  testing::TempDir dir;
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment("configs/uavbs/proposed_cpu.toml", {"run.seed=7"}), options).run();
  const auto history = nlohmann::json::parse(read_text_file(options.run_dir / "eval_history.json"));
  const auto& final_evaluation = history.back();
  const double connection = final_evaluation["connection_ratio"].get<double>();
  std::printf("proposed_cpu, N = 20, -4.4 dB, seed 7: connection %.3f, slots to full %s\n", connection,
              final_evaluation["steps_to_full"].dump().c_str());
  EXPECT_EQ(connection, 1.0);
  ASSERT_TRUE(final_evaluation["steps_to_full"].is_number());
  EXPECT_LE(final_evaluation["steps_to_full"].get<double>(), 9.0);
}

// The same preset on the native backend (algo.network.backend, tests/dqn checks it computes what
// the torch backend computes), trained as a population of seeds 1-4 in one process: every run
// serves every user in its final greedy evaluation, within the paper's 9 slots on average.
TEST(UavbsLearning, ProposedCpuOnTheNativeBackendServesEveryUserAtN20OnEachOfFourSeeds) {
  testing::TempDir dir;
  PopulationOptions options;
  options.root = dir.path() / "population";
  const std::vector<PopulationRun> runs = train_population(
      "configs/uavbs/proposed_cpu.toml", {"algo.network.backend=\"native\"", "trainer.progress=\"none\""}, {1, 2, 3, 4},
      options);
  double slots = 0.0;
  for (const PopulationRun& run : runs) {
    ASSERT_EQ(run.error, "") << "seed " << run.seed;
    const auto history = nlohmann::json::parse(read_text_file(run.run_dir / "eval_history.json"));
    const auto& final_evaluation = history.back();
    const double connection = final_evaluation["connection_ratio"].get<double>();
    std::printf("proposed_cpu, native backend, N = 20, -4.4 dB, seed %llu: connection %.3f, slots to full %s\n",
                static_cast<unsigned long long>(run.seed), connection, final_evaluation["steps_to_full"].dump().c_str());
    EXPECT_EQ(connection, 1.0) << "seed " << run.seed;
    ASSERT_TRUE(final_evaluation["steps_to_full"].is_number()) << "seed " << run.seed;
    slots += final_evaluation["steps_to_full"].get<double>();
  }
  EXPECT_LE(slots / static_cast<double>(runs.size()), 9.0);
}

// Greedy episodes of `experiment`'s learner (loaded from `run_dir` when given) on the layouts of
// seeds first_seed .. first_seed + episodes - 1: the fraction fully served, and the mean slots to
// full association with an unfinished episode counted as the horizon.
std::pair<double, double> held_out_results(const Experiment& experiment, const std::filesystem::path& run_dir,
                                           std::uint64_t first_seed, int episodes) {
  auto env = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  auto learner = make_learner(*experiment.algorithm, env->spec(), experiment.algo_params,
                              run_learner_context(experiment, 1));
  if (!run_dir.empty()) load_latest_checkpoint(run_dir, *learner);
  double full = 0.0, slots = 0.0;
  for (const EpisodeResult& result : evaluate(*env, *learner, first_seed, episodes)) {
    const bool served = result.metrics.scalars.at("full_association") == 1.0;
    full += served;
    slots += served ? result.metrics.scalars.at("steps_to_full") : env->spec().horizon;
  }
  return {full / episodes, slots / episodes};
}

// One policy for every layout (configs/uavbs/general_cpu.toml: the entity network, a new layout
// every episode) trained for 300 episodes at N = 20 (a third of its budget) serves 20 held-out layouts (evaluation seeds that no
// training episode uses) at least 90% fully and in at most half of random actions' slots, an
// unfinished episode counting as the horizon (random: about 32 of 60 slots at N = 20).
TEST(UavbsLearning, TheEntityPresetServesHeldOutLayoutsInHalfRandomsSlotsAtN20) {
  testing::TempDir dir;
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment("configs/uavbs/general_cpu.toml",
                          {"run.seed=3", "scenario.users.count_range=[20, 20]", "trainer.episodes=300",
                           "algo.epsilon.decay=0.0035", "trainer.eval_every=0", "trainer.progress=\"none\""}),
          options)
      .run();
  const std::uint64_t held_out = 9000000;
  const auto [full, slots] = held_out_results(load_run_experiment(options.run_dir), options.run_dir, held_out, 20);
  const auto [random_full, random_slots] =
      held_out_results(load_experiment("configs/uavbs/random.toml", {"scenario.users.layout=\"per_episode\""}), {},
                       held_out, 20);
  std::printf("general_cpu, N = 20, 300 episodes, seed 3, 20 held-out layouts: %.0f%% fully served in %.2f slots; "
              "random %.0f%% in %.2f slots\n",
              100 * full, slots, 100 * random_full, random_slots);
  EXPECT_GE(full, 0.9);
  EXPECT_LE(slots, 0.5 * random_slots);
}

}  // namespace
}  // namespace marl
