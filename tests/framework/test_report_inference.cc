// Inference cost (paper Table VIII): the trainer's summary.json "inference" block, the results
// store's inference table, `marl report`'s Table VIII, and stores from before that table.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "framework/core/io.h"
#include "framework/experiments/report.h"
#include "framework/experiments/results_store.h"
#include "framework/experiments/sweep.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;
using marl::testing::TempDir;

// A matrix game of 3 steps per episode; the final evaluation has 4 episodes, so 12 timed acts.
const char* kBase =
    "[run]\nseed = 2\n[trainer]\nepisodes = 30\neval_every = 30\neval_episodes = 4\ncheckpoint_every = 0\n"
    "progress = \"none\"\nthreads = 1\ntensorboard = false\n[scenario]\nname = \"matrix_game\"\nsteps = 3\n";

nlohmann::json train_and_read_summary(const TempDir& dir, const std::string& name, const std::string& algo) {
  const auto config = dir.write(name + ".toml", kBase + algo);
  TrainOptions options;
  options.run_dir = dir.path() / name;
  Trainer(load_experiment(config.string(), {}), options).run();
  return nlohmann::json::parse(read_text_file(options.run_dir / "summary.json"));
}

TEST(InferenceCost, SummaryHoldsTheActingNetworksAndTheMeasuredLatency) {
  TempDir dir;
  // Two agents, 2-value observations, 3 actions: per agent 2 -> 8 -> 3 is
  // 2*(2*8 + 8*3) + (8 + 3) + 8 = 99 FLOPs and (16 + 8) + (24 + 3) = 51 parameters.
  const auto dqn = train_and_read_summary(
      dir, "dqn", "[algo]\nname = \"dqn\"\nnetwork.hidden = [8]\nbatch_size = 8\nreplay.warmup = 8\n");
  const auto& inference = dqn["inference"];
  ASSERT_TRUE(inference.is_object()) << dqn.dump(1);
  const Experiment experiment = load_run_experiment(dir.path() / "dqn");
  const auto env = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  ASSERT_EQ(env->spec().obs_dim, 2) << "the hand count assumes matrix_game's 2-value observation";
  EXPECT_EQ(inference["flops_per_step"], 2 * 99);
  EXPECT_EQ(inference["parameters"], 2 * 51);
  EXPECT_EQ(inference["networks"], "q_network 2 x 2-8-3");
  EXPECT_EQ(inference["acts_timed"], 12);
  EXPECT_EQ(inference["threads"], 1);
  const double median = inference["latency_us_median"].get<double>();
  EXPECT_GT(median, 0.0);
  EXPECT_GE(inference["latency_us_p90"].get<double>(), median);
  EXPECT_LT(median, 1e6) << "one act of two 2-8-3 networks takes microseconds, not seconds";

  // A baseline: no network, so 0 FLOPs; its cost is its latency alone.
  const auto random = train_and_read_summary(dir, "random", "[algo]\nname = \"random\"\n");
  EXPECT_EQ(random["inference"]["flops_per_step"], 0);
  EXPECT_EQ(random["inference"]["parameters"], 0);
  EXPECT_EQ(random["inference"]["networks"], "");
  EXPECT_GT(random["inference"]["latency_us_median"].get<double>(), 0.0);
}

TEST(InferenceCost, StoreAndReportCarryTableEight) {
  TempDir dir;
  const std::string climbing = fs::absolute("configs/matrix_game/climbing.toml").string();
  const auto config = dir.write("dqn.toml", std::string("extends = \"") + climbing +
                                                "\"\n[algo]\nname = \"dqn\"\nnetwork.hidden = [8]\nbatch_size = 8\n"
                                                "replay.warmup = 8\n");
  const auto file = dir.write("s.toml", "[sweep]\nname = \"t8\"\nout_dir = \"" + (dir.path() / "out").string() +
                                            "\"\nconfigs = [\"" + climbing + "\", \"" + config.string() +
                                            "\"]\nset = [\"trainer.episodes=20\", \"trainer.eval_episodes=3\", "
                                            "\"trainer.progress=\\\"none\\\"\", \"trainer.threads=1\"]\n"
                                            "[grid]\n\"run.seed\" = [1, 2]\n");
  const Sweep sweep = load_sweep(file.string());
  ASSERT_EQ(sweep.runs.size(), 4u);
  // Trained in this process (the sweep's child processes are tested elsewhere).
  for (const auto& run : sweep.runs) {
    TrainOptions options;
    options.run_dir = run.run_dir;
    Trainer(load_experiment(run.config, run.overrides), options).run();
  }
  EXPECT_EQ(write_results_store(sweep), 4);
  const fs::path store = sweep.folder / "results.sqlite";
  const auto costs = read_inference_costs(store);
  ASSERT_EQ(costs.size(), 4u);
  for (const auto& cost : costs) {
    EXPECT_EQ(cost.flops_per_step, cost.config == "dqn" ? 2 * 99 : 0) << cost.run;
    EXPECT_EQ(cost.parameters, cost.config == "dqn" ? 2 * 51 : 0) << cost.run;
    EXPECT_GT(cost.latency_us_median, 0.0) << cost.run;
    EXPECT_GE(cost.latency_us_p90, cost.latency_us_median) << cost.run;
    EXPECT_EQ(cost.threads, 1);
    // The latencies are measured, so their values come from the source the store copies: the
    // run's own summary.json, each into its own column (median and p90 of 12 acts differ at
    // nanosecond resolution, so a swapped or duplicated column shows).
    const auto run = std::find_if(sweep.runs.begin(), sweep.runs.end(), [&](const auto& r) { return r.name == cost.run; });
    ASSERT_NE(run, sweep.runs.end()) << cost.run;
    const auto measured = nlohmann::json::parse(read_text_file(run->run_dir / "summary.json")).at("inference");
    EXPECT_EQ(cost.latency_us_median, measured.at("latency_us_median").get<double>()) << cost.run;
    EXPECT_EQ(cost.latency_us_p90, measured.at("latency_us_p90").get<double>()) << cost.run;
    EXPECT_EQ(cost.networks, measured.at("networks").get<std::string>()) << cost.run;
  }

  const auto results = read_results_store(store);
  // matrix_game declares no report: the default one (the final return), whose titles name no paper.
  const ReportSpec spec = read_report_spec(store);
  const std::string text = render_report(results, ReportFormat::Text, spec, costs);
  EXPECT_THAT(text, HasSubstr("Inference cost per joint greedy act\n"));
  EXPECT_THAT(text, HasSubstr("acting networks"));
  EXPECT_THAT(text, HasSubstr("q_network 2 x 2-8-3"));
  EXPECT_THAT(text, HasSubstr("Final greedy return"));
  EXPECT_THAT(text, Not(HasSubstr("Table")));
  const std::string markdown = render_report(results, ReportFormat::Markdown, spec, costs);
  EXPECT_THAT(markdown, HasSubstr("### Inference cost per joint greedy act\n"));
  EXPECT_THAT(markdown, HasSubstr("| climbing  | none "));
  // CSV: one row per base config (seeds pooled): FLOPs, parameters, then the latencies.
  const std::string csv = render_report(results, ReportFormat::Csv, spec, costs);
  EXPECT_THAT(csv, HasSubstr("# Inference cost per joint greedy act\n"
                             "algorithm,acting networks,FLOPs/step,parameters,latency median (us),latency p90 (us),"
                             "threads,runs\n"));
  EXPECT_THAT(csv, HasSubstr("\nclimbing,none,0,0,"));
  EXPECT_THAT(csv, HasSubstr("\ndqn,q_network 2 x 2-8-3,198,102,"));
  EXPECT_THAT(csv, HasSubstr(",1,2\n"));  // threads 1, 2 runs per row
  // Without the costs (an old store) the table is left out.
  EXPECT_THAT(render_report(results, ReportFormat::Text, spec), Not(HasSubstr("Inference cost")));
}

TEST(InferenceCost, AStoreFromBeforeTheInferenceTableStillOpens) {
  TempDir dir;
  const fs::path store = dir.path() / "results.sqlite";
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(store.c_str(), &db), SQLITE_OK);
  // The schema as it was before Table VIII.
  ASSERT_EQ(sqlite3_exec(db,
                         "CREATE TABLE runs(run TEXT PRIMARY KEY, config TEXT, algorithm TEXT, scenario TEXT, seed INTEGER,"
                         " episodes INTEGER, total_steps INTEGER, wall_s REAL);"
                         "CREATE TABLE grid(run TEXT, key TEXT, value TEXT);"
                         "CREATE TABLE final_metrics(run TEXT, metric TEXT, mean REAL, std REAL, ci95_low REAL,"
                         " ci95_high REAL, count INTEGER);"
                         "CREATE TABLE eval_episodes(run TEXT, train_episode INTEGER, eval_episode INTEGER, seed INTEGER,"
                         " metric TEXT, value REAL);"
                         "INSERT INTO runs VALUES('a', 'climbing', 'random', 'matrix_game', 1, 10, 10, 0.5);"
                         "INSERT INTO final_metrics VALUES('a', 'return', 7.5, 0, 7.5, 7.5, 3);",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  EXPECT_TRUE(read_inference_costs(store).empty());
  const auto results = read_results_store(store);
  ASSERT_EQ(results.size(), 1u);
  // No report table either: the declaration of the scenario its runs share (matrix_game: the default).
  const std::string text = render_report(results, ReportFormat::Text, read_report_spec(store), read_inference_costs(store));
  EXPECT_THAT(text, HasSubstr("Final greedy return"));
  EXPECT_THAT(text, HasSubstr("7.50 (n=1)"));
  EXPECT_THAT(text, Not(HasSubstr("Inference cost")));
}

}  // namespace
}  // namespace marl
