// The aggregates of `marl report --aggregate` (framework/experiments/aggregate_statistics.h and
// aggregate_report.h): each statistic on values worked by hand, the stratified resample's
// strata, the normalisation by reference methods and its refusals, the rendered tables, and
// the command on a real sweep. python/tests/test_aggregates.py checks the same statistics
// against rliable.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "framework/core/error.h"
#include "framework/core/io.h"
#include "framework/experiments/aggregate_report.h"
#include "framework/experiments/aggregate_statistics.h"
#include "framework/experiments/results_store.h"
#include "framework/experiments/sweep.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;
using marl::testing::error_of;
using marl::testing::TempDir;

TEST(Aggregates, InterquartileMeanCutsAQuarterAtEachEnd) {
  // 4 runs: one cut at each end, the mean of the middle two.
  EXPECT_DOUBLE_EQ(interquartile_mean({4.0, 1.0, 100.0, 3.0}), 3.5);
  // 10 runs: floor(10 / 4) = 2 cut at each end (scipy's trim_mean), the mean of 3..8.
  EXPECT_DOUBLE_EQ(interquartile_mean({10, 1, 9, 2, 8, 3, 7, 4, 6, 5}), (3.0 + 4 + 5 + 6 + 7 + 8) / 6.0);
  // 3 runs: nothing cut.
  EXPECT_DOUBLE_EQ(interquartile_mean({1.0, 2.0, 9.0}), 4.0);
  EXPECT_TRUE(std::isnan(interquartile_mean({})));
}

TEST(Aggregates, IqmPoolsEveryRunOfEveryTask) {
  // 2 tasks x 2 runs: the IQM of {0, 10, 2, 4} is the mean of 2 and 4, not a mean of task IQMs.
  const TaskScores scores{{{0.0, 10.0}, {2.0, 4.0}}};
  EXPECT_DOUBLE_EQ(aggregate_iqm(scores), 3.0);
}

TEST(Aggregates, MedianAndMeanAreOfTheTaskMeans) {
  // Task means 2, 6 and 3 (a task with one run, a task with three).
  const TaskScores scores{{{1.0, 3.0}, {6.0}, {1.0, 2.0, 6.0}}};
  EXPECT_DOUBLE_EQ(aggregate_median(scores), 3.0);
  EXPECT_DOUBLE_EQ(aggregate_mean(scores), 11.0 / 3.0);
  // Two tasks: the median is the midpoint of the two task means.
  EXPECT_DOUBLE_EQ(aggregate_median(TaskScores{{{1.0}, {4.0}}}), 2.5);
}

TEST(Aggregates, OptimalityGapClipsAtGamma) {
  // 1 - mean(0.5, 1, 0.8, -0.1): 1.2 counts as 1.
  const TaskScores scores{{{0.5, 1.2}, {0.8, -0.1}}};
  EXPECT_DOUBLE_EQ(aggregate_optimality_gap(scores), 1.0 - 0.55);
  EXPECT_DOUBLE_EQ(aggregate_optimality_gap(scores, 2.0), 2.0 - 0.6);
}

TEST(Aggregates, ProbabilityOfImprovementCountsPairsWithHalfTies) {
  // Task 0: x {1, 2, 3} against y {2, 2}: (0 + 0) + (0.5 + 0.5) + (1 + 1) = 3 of 6 pairs.
  // Task 1: x {5} against y {1, 2}: both pairs. The mean over tasks: (0.5 + 1) / 2.
  const TaskScores x{{{1.0, 2.0, 3.0}, {5.0}}};
  const TaskScores y{{{2.0, 2.0}, {1.0, 2.0}}};
  EXPECT_DOUBLE_EQ(probability_of_improvement(x, y), 0.75);
  // Task 0 the other way: 3 of 6; task 1: none.
  EXPECT_DOUBLE_EQ(probability_of_improvement(y, x), 0.25);
  EXPECT_DOUBLE_EQ(probability_of_improvement(x, x), 0.5);
  EXPECT_THROW(probability_of_improvement(x, TaskScores{{{1.0}}}), Error);
}

TEST(Aggregates, ScoreDistributionIsTheShareStrictlyAboveTau) {
  const TaskScores scores{{{0.0, 0.5}, {1.0, 1.5}}};
  EXPECT_DOUBLE_EQ(score_distribution(scores, 0.5), 0.5);
  EXPECT_DOUBLE_EQ(score_distribution(scores, -1.0), 1.0);
  EXPECT_DOUBLE_EQ(score_distribution(scores, 1.5), 0.0);
}

TEST(Aggregates, PercentileInterpolatesBetweenOrderStatistics) {
  const std::vector<double> sorted = {1.0, 2.0, 3.0, 4.0};
  EXPECT_DOUBLE_EQ(percentile_of_sorted(sorted, 0.5), 2.5);
  // numpy.percentile([1, 2, 3, 4], 2.5): position 0.075.
  EXPECT_DOUBLE_EQ(percentile_of_sorted(sorted, 0.025), 1.075);
  EXPECT_DOUBLE_EQ(percentile_of_sorted(sorted, 1.0), 4.0);
}

TEST(Aggregates, AStratifiedResampleNeverMixesTasks) {
  // Task 0 holds 0..4, task 1 holds 100..102: every draw of a task comes from its own runs, and
  // each task keeps its number of runs.
  const TaskScores scores{{{0, 1, 2, 3, 4}, {100, 101, 102}}};
  Rng rng(7);
  std::set<double> seen_first;
  for (int r = 0; r < 500; ++r) {
    const TaskScores drawn = stratified_resample(scores, rng);
    ASSERT_EQ(drawn.by_task.size(), 2u);
    ASSERT_EQ(drawn.by_task[0].size(), 5u);
    ASSERT_EQ(drawn.by_task[1].size(), 3u);
    for (double v : drawn.by_task[0]) {
      EXPECT_TRUE(v >= 0 && v <= 4) << v;
      seen_first.insert(v);
    }
    for (double v : drawn.by_task[1]) EXPECT_TRUE(v >= 100 && v <= 102) << v;
  }
  EXPECT_EQ(seen_first.size(), 5u) << "every run of task 0 is drawn";
}

TEST(Aggregates, TheBootstrapIntervalOfTwoRunsIsTheirRangeAndReproducible) {
  // One task, runs {0, 1}: a resample's mean is 0, 0.5 or 1 (1/4, 1/2, 1/4), so the 95%
  // interval runs from 0 to 1; the estimate is the scores' own mean.
  const TaskScores scores{{{0.0, 1.0}}};
  const ScoreStatistic mean = [](const TaskScores& s) { return std::vector<double>{aggregate_mean(s)}; };
  const auto interval = stratified_bootstrap(scores, mean, {4000, 0.95, 3}).front();
  EXPECT_DOUBLE_EQ(interval.estimate, 0.5);
  EXPECT_DOUBLE_EQ(interval.low, 0.0);
  EXPECT_DOUBLE_EQ(interval.high, 1.0);
  // A 40% interval lies inside the middle mass of 0.5.
  const auto narrow = stratified_bootstrap(scores, mean, {4000, 0.4, 3}).front();
  EXPECT_DOUBLE_EQ(narrow.low, 0.5);
  EXPECT_DOUBLE_EQ(narrow.high, 0.5);
  // The same seed gives the same interval, another seed (most likely) another one.
  const TaskScores spread{{{0.1, 0.9, 0.4, 0.7, 0.2}, {0.3, 0.8, 0.5}}};
  const ScoreStatistic iqm = [](const TaskScores& s) { return std::vector<double>{aggregate_iqm(s)}; };
  const auto first = stratified_bootstrap(spread, iqm, {500, 0.95, 11}).front();
  const auto again = stratified_bootstrap(spread, iqm, {500, 0.95, 11}).front();
  EXPECT_EQ(first.low, again.low);
  EXPECT_EQ(first.high, again.high);
  EXPECT_NE(bootstrap_stream_seed(11, "a"), bootstrap_stream_seed(11, "b"));
  EXPECT_THROW(stratified_bootstrap(spread, iqm, {0, 0.95, 1}), Error);
  EXPECT_THROW(stratified_bootstrap(TaskScores{{{1.0}, {}}}, iqm, {10, 0.95, 1}), Error);
}

TEST(Aggregates, ThePairBootstrapResamplesEachMethodOnItsOwn) {
  // X always beats Y on the one task: every resample gives P = 1.
  const TaskScores x{{{5.0, 6.0, 7.0}}}, y{{{1.0, 2.0}}};
  const PairStatistic improvement = [](const TaskScores& a, const TaskScores& b) {
    return std::vector<double>{probability_of_improvement(a, b)};
  };
  const auto always = stratified_bootstrap(x, y, improvement, {300, 0.95, 5}).front();
  EXPECT_DOUBLE_EQ(always.estimate, 1.0);
  EXPECT_DOUBLE_EQ(always.low, 1.0);
  EXPECT_DOUBLE_EQ(always.high, 1.0);
  // Overlapping runs: the interval holds the estimate and spans something.
  const TaskScores a{{{1.0, 3.0, 5.0, 7.0}}}, b{{{2.0, 4.0, 6.0}}};
  const auto overlap = stratified_bootstrap(a, b, improvement, {2000, 0.95, 5}).front();
  EXPECT_DOUBLE_EQ(overlap.estimate, 6.0 / 12.0);
  EXPECT_LT(overlap.low, overlap.estimate);
  EXPECT_GT(overlap.high, overlap.estimate);
}

// Results as the store gives them: method (config stem), task (users), seed, final mean.
StoredResult result(const std::string& config, int users, std::int64_t seed, double mean,
                    const std::string& metric = "steps") {
  StoredResult r;
  r.run = config + "_" + std::to_string(users) + "_" + std::to_string(seed);
  r.config = config;
  r.algorithm = config;
  r.grid = {{"run.seed", std::to_string(seed)}, {"scenario.users.count", std::to_string(users)}};
  r.seed = seed;
  r.metric = metric;
  r.mean = mean;
  return r;
}

const NormalisedScore kSlots{"slots", "steps", "random", 0.0, "planner", 1.0, true};

TEST(AggregateReport, ScoresAreNormalisedByTheReferencesOfTheirOwnSeed) {
  const std::vector<StoredResult> results = {
      result("random", 20, 1, 40), result("planner", 20, 1, 10), result("x", 20, 1, 25),
      result("random", 20, 2, 50), result("planner", 20, 2, 20), result("x", 20, 2, 20),
  };
  const ScoreRuns runs = normalised_score_runs(results, kSlots);
  ASSERT_EQ(runs.tasks, std::vector<std::string>{"scenario.users.count=20"});
  ASSERT_EQ(runs.methods, (std::vector<std::string>{"planner", "random", "x"}));
  // x: seed 1 (25 - 40) / (10 - 40) = 0.5, seed 2 (20 - 50) / (20 - 50) = 1.
  EXPECT_EQ(runs.scores[2].by_task[0], (std::vector<double>{0.5, 1.0}));
  EXPECT_EQ(runs.scores[0].by_task[0], (std::vector<double>{1.0, 1.0}));
  EXPECT_EQ(runs.scores[1].by_task[0], (std::vector<double>{0.0, 0.0}));
  // Not paired: each task's reference is the mean over its seeds (random 45, planner 15).
  NormalisedScore unpaired = kSlots;
  unpaired.pair_by_seed = false;
  const ScoreRuns pooled = normalised_score_runs(results, unpaired);
  EXPECT_DOUBLE_EQ(pooled.scores[2].by_task[0][0], (25.0 - 45.0) / (15.0 - 45.0));
  // Fixed references: the metric as it is.
  const NormalisedScore as_is{"steps", "steps", "", 0.0, "", 1.0, false};
  EXPECT_EQ(normalised_score_runs(results, as_is).scores[2].by_task[0], (std::vector<double>{25.0, 20.0}));
}

TEST(AggregateReport, MissingReferencesAreRefusedByName) {
  const std::vector<StoredResult> no_planner = {result("random", 20, 1, 40), result("x", 20, 1, 25)};
  try {
    normalised_score_runs(no_planner, kSlots);
    FAIL() << "a missing reference was accepted";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("planner"));
    EXPECT_THAT(e.what(), HasSubstr("methods present: random, x"));
  }
  // Paired, the planner lacking seed 2.
  const std::vector<StoredResult> unpaired_seed = {result("random", 20, 1, 40), result("planner", 20, 1, 10),
                                                   result("random", 20, 2, 40), result("x", 20, 2, 25)};
  try {
    normalised_score_runs(unpaired_seed, kSlots);
    FAIL() << "a run without its seed's reference was accepted";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("planner has no finished run on task scenario.users.count=20 with run.seed 2"));
  }
  // References that coincide leave the score undefined.
  const std::vector<StoredResult> level = {result("random", 20, 1, 10), result("planner", 20, 1, 10), result("x", 20, 1, 10)};
  EXPECT_THROW(normalised_score_runs(level, kSlots), Error);
}

TEST(AggregateReport, AMethodMissingATaskIsLeftOutWithANote) {
  const std::vector<StoredResult> results = {
      result("random", 20, 1, 40), result("planner", 20, 1, 10), result("x", 20, 1, 25), result("y", 20, 1, 30),
      result("random", 40, 1, 50), result("planner", 40, 1, 20), result("x", 40, 1, 20),
  };
  const ScoreRuns runs = normalised_score_runs(results, kSlots);
  EXPECT_EQ(runs.methods, (std::vector<std::string>{"planner", "random", "x"}));
  ASSERT_EQ(runs.notes.size(), 1u);
  EXPECT_THAT(runs.notes[0], HasSubstr("y is left out: no finished run on scenario.users.count=40"));
}

TEST(AggregateReport, TablesHoldEveryEstimateInEveryFormat) {
  std::vector<StoredResult> results;
  for (int seed = 1; seed <= 4; ++seed) {
    results.push_back(result("random", 20, seed, 40));
    results.push_back(result("planner", 20, seed, 10));
    results.push_back(result("x", 20, seed, 10 + 5 * seed));  // 0.83, 0.67, 0.5, 0.33
  }
  AggregateSettings settings;
  settings.resamples = 200;
  settings.curve_resamples = 100;
  const std::vector<ScoreAggregates> aggregates = {compute_aggregates(results, {}, kSlots, settings)};
  const ScoreAggregates& a = aggregates.front();
  // The ranking: by IQM, the highest first.
  ASSERT_EQ(a.runs.methods, (std::vector<std::string>{"planner", "x", "random"}));
  // x's IQM: the mean of its middle two scores (0.5 and 2/3).
  EXPECT_NEAR(a.aggregates[1][0].estimate, (0.5 + 2.0 / 3.0) / 2.0, 1e-12);
  EXPECT_DOUBLE_EQ(a.probability[0][1].estimate, 1.0);  // the planner beats x on every pair
  EXPECT_DOUBLE_EQ(a.probability[1][2].estimate, 1.0);  // x beats random on every pair
  EXPECT_DOUBLE_EQ(a.probability[2][1].estimate, 0.0);
  EXPECT_TRUE(std::isnan(a.probability[1][1].estimate));
  EXPECT_EQ(a.runs.scores[1].by_task[0].size(), 4u);
  const std::string markdown = render_aggregates(aggregates, settings, ReportFormat::Markdown);
  EXPECT_THAT(markdown, HasSubstr("### Aggregate slots (random = 0, planner = 1, on each run's seed), 1 task,"));
  EXPECT_THAT(markdown, HasSubstr("| x "));
  EXPECT_THAT(markdown, HasSubstr("0.58 ["));
  EXPECT_THAT(markdown, HasSubstr("P(row > column)"));
  EXPECT_THAT(markdown, HasSubstr("tau = 0.50"));
  const std::string latex = render_aggregates(aggregates, settings, ReportFormat::Latex);
  EXPECT_THAT(latex, HasSubstr("\\begin{tabular}{lrrrrr}"));
  EXPECT_THAT(latex, HasSubstr("P(row $>$ column)"));
  EXPECT_THAT(latex, HasSubstr("optimality gap & runs x tasks \\\\"));
  const std::string csv = render_aggregates(aggregates, settings, ReportFormat::Csv);
  EXPECT_THAT(csv, HasSubstr("x,IQM,0.583333333,"));
  TempDir dir;
  write_aggregate_files(aggregates, dir.path() / "aggregates");
  const std::string summary = read_text_file(dir.path() / "aggregates" / "aggregates.csv");
  EXPECT_THAT(summary, HasSubstr("score,method,statistic,estimate,low,high,runs_x_tasks\n"));
  EXPECT_THAT(summary, HasSubstr("slots,x,IQM,0.58333333333333"));
  EXPECT_THAT(read_text_file(dir.path() / "aggregates" / "probability_of_improvement.csv"), HasSubstr("slots,planner,x,1,1,1\n"));
  EXPECT_THAT(read_text_file(dir.path() / "aggregates" / "performance_profile.csv"), HasSubstr("slots,x,0.5,"));
}

TEST(AggregateReport, CurvesNormaliseEachEvaluationByTheFinalReferences) {
  std::vector<StoredResult> results;
  std::vector<StoredCurve> curves;
  for (int seed = 1; seed <= 2; ++seed) {
    results.push_back(result("random", 20, seed, 40));
    results.push_back(result("planner", 20, seed, 10));
    results.push_back(result("x", 20, seed, 10));
    StoredCurve curve;
    curve.run = "x";
    curve.config = "x";
    curve.grid = {{"run.seed", std::to_string(seed)}, {"scenario.users.count", "20"}};
    curve.seed = seed;
    curve.points = {{10, 40.0}, {20, 25.0}, {30, 10.0}};
    curves.push_back(curve);
  }
  AggregateSettings settings;
  settings.resamples = 50;
  settings.curve_resamples = 50;
  const ScoreAggregates a = compute_aggregates(results, curves, kSlots, settings);
  const auto x = std::find(a.runs.methods.begin(), a.runs.methods.end(), "x") - a.runs.methods.begin();
  ASSERT_EQ(a.curves[static_cast<std::size_t>(x)].size(), 3u);
  EXPECT_DOUBLE_EQ(a.curves[static_cast<std::size_t>(x)][0].iqm.estimate, 0.0);
  EXPECT_DOUBLE_EQ(a.curves[static_cast<std::size_t>(x)][1].iqm.estimate, 0.5);
  EXPECT_DOUBLE_EQ(a.curves[static_cast<std::size_t>(x)][2].iqm.estimate, 1.0);
  EXPECT_EQ(a.curves[static_cast<std::size_t>(x)][2].train_episode, 30);
  EXPECT_EQ(a.curves[static_cast<std::size_t>(x)][2].runs, 2);
}

}  // namespace
}  // namespace marl

namespace marl {
namespace {

// A sweep's [report] replaces the keys it writes and keeps the scenario's others: uavbs's tables
// and columns stay beside the sweep's own score. A score without a metric is refused by entry.
TEST(AggregateReport, ASweepsScoresReplaceTheScenariosAndKeepItsTables) {
  TempDir dir;
  const std::string random = fs::absolute("configs/uavbs/random.toml").string();
  const std::string head = "[sweep]\nname = \"u\"\nout_dir = \"" + (dir.path() / "out").string() + "\"\nconfigs = [\"" +
                           random + "\"]\n[grid]\n\"run.seed\" = [1, 2]\n";
  const Sweep plain = load_sweep(dir.write("plain.toml", head).string());
  ASSERT_EQ(plain.report.scores.size(), 2u);
  EXPECT_EQ(plain.report.scores[0].one_method, "planner");
  const Sweep own = load_sweep(
      dir.write("own.toml", head + "[[report.scores]]\nname = \"power\"\nmetric = \"avg_power_w\"\n"
                                   "[report.aggregate]\nresamples = 900\n")
          .string());
  ASSERT_EQ(own.report.scores.size(), 1u);
  EXPECT_EQ(own.report.scores[0].metric, "avg_power_w");
  EXPECT_EQ(own.report.aggregate.resamples, 900);
  EXPECT_EQ(own.report.aggregate.curve_resamples, AggregateSettings{}.curve_resamples);
  EXPECT_EQ(own.report.tables.size(), plain.report.tables.size());
  EXPECT_EQ(own.report.column_axes, plain.report.column_axes);
  EXPECT_THAT(error_of([&] {
                load_sweep(dir.write("bad.toml", head + "[[report.scores]]\nname = \"power\"\n").string());
              }),
              HasSubstr("[[report.scores]] entry 1 needs a name and a metric"));
}

// `marl report --aggregate` on a sweep it trained: DQN and random on the penalty game at two
// noise levels (the tasks), 2 seeds each, scored by the matrix game's declaration (plays at the
// optimum, as it is).
TEST(AggregateReport, TheCommandPrintsAndWritesTheAggregatesOfASweep) {
  TempDir dir;
  const std::string dqn = fs::absolute("configs/tests/penalty_dqn.toml").string();
  const std::string random = fs::absolute("configs/matrix_game/penalty.toml").string();
  const std::string head = "[sweep]\nname = \"a\"\nout_dir = \"" + (dir.path() / "out").string() + "\"\nconfigs = [\"" +
                           dqn + "\", \"" + random + "\"]\nset = [\"trainer.eval_episodes=3\"]\n";
  const std::string grid = "[grid]\n\"scenario.noise_std\" = [0.0, 0.5]\n\"run.seed\" = [1, 2]\n";
  const auto file = dir.write("s.toml", head + grid);
  const auto trained = marl::testing::run_command(std::string(MARL_BINARY_PATH) + " sweep " + file.string() + " --jobs 2");
  ASSERT_EQ(trained.exit_code, 0) << trained.output;
  const fs::path folder = dir.path() / "out" / "a";
  const auto printed = marl::testing::run_command(std::string(MARL_BINARY_PATH) + " report " + folder.string() +
                                                  " --aggregate --format markdown --resamples 300 --out " +
                                                  (dir.path() / "figures").string());
  ASSERT_EQ(printed.exit_code, 0) << printed.output;
  EXPECT_THAT(printed.output, HasSubstr("### Aggregate plays at the optimum (as it is), 2 tasks"));
  EXPECT_THAT(printed.output, HasSubstr("300 resamples"));
  EXPECT_THAT(printed.output, HasSubstr("| penalty_dqn "));
  EXPECT_THAT(printed.output, HasSubstr("### Probability of improvement, plays at the optimum"));
  for (const char* name : {"aggregates.csv", "probability_of_improvement.csv", "performance_profile.csv", "sample_efficiency.csv"})
    EXPECT_TRUE(fs::exists(dir.path() / "figures" / name)) << name;
  // penalty_dqn evaluates during training too: its curve has more than the final point.
  EXPECT_THAT(read_text_file(dir.path() / "figures" / "sample_efficiency.csv"), HasSubstr("plays at the optimum,penalty_dqn,"));
  // The same bootstrap seed gives the same table; the options belong to --aggregate.
  const auto again = marl::testing::run_command(std::string(MARL_BINARY_PATH) + " report " + folder.string() +
                                                " --aggregate --format markdown --resamples 300");
  EXPECT_EQ(again.output, printed.output);
  const auto stray = marl::testing::run_command(std::string(MARL_BINARY_PATH) + " report " + folder.string() + " --resamples 3");
  EXPECT_NE(stray.exit_code, 0);
  EXPECT_THAT(stray.output, HasSubstr("go with --aggregate"));

  // A store written before --aggregate existed (its report declaration has no scores) is scored
  // as its scenario declares.
  {
    const fs::path store = folder / "results.sqlite";
    nlohmann::json spec = report_spec_json(read_report_spec(store));
    spec.erase("scores");
    spec.erase("aggregate");
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open_v2(store.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr), SQLITE_OK);
    const std::string update = "UPDATE report SET spec = '" + spec.dump() + "'";
    ASSERT_EQ(sqlite3_exec(db, update.c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(db);
    const ReportSpec old = read_report_spec(store);
    ASSERT_EQ(old.scores.size(), 1u);
    EXPECT_EQ(old.scores[0].metric, "optimal_rate");
  }

  // A sweep's own score whose reference method it never ran is refused by name.
  const auto declared = dir.write("t.toml", head + "[[report.scores]]\nname = \"return\"\nmetric = \"return\"\n"
                                                   "zero_method = \"penalty\"\none_method = \"oracle\"\n" + grid);
  const auto rerun = marl::testing::run_command(std::string(MARL_BINARY_PATH) + " sweep " + declared.string() + " --jobs 2");
  ASSERT_EQ(rerun.exit_code, 0) << rerun.output;
  const auto refused = marl::testing::run_command(std::string(MARL_BINARY_PATH) + " report " + folder.string() + " --aggregate");
  EXPECT_NE(refused.exit_code, 0);
  EXPECT_THAT(refused.output, HasSubstr("the reference method(s) oracle have no finished run"));
}

}  // namespace
}  // namespace marl
