#pragma once
// `marl report DIR --aggregate`: a sweep's methods compared across runs x tasks by the
// statistics of aggregate_statistics.h, on the normalised scores the report declares
// (ReportSpec::scores: the scenario's, or the sweep file's [report]).
//
//   method  a base config (its stem) with the run's values of the grid's algo.* keys
//           ("madqn_cpu", "dqn_cpu,algo.learning_rate=0.001"), as in marl_eval.json;
//   task    the run's other grid values but run.seed ("scenario.users.count=20,..."),
//           "default" where there are none;
//   run     one training seed of a method on a task: its score is its final greedy
//           evaluation's mean of the score's metric, normalised by the references.
//
// Per score: IQM, median, mean and optimality gap (gamma = 1) per method with stratified
// bootstrap intervals; P(X > Y) for every ordered pair of methods; the performance profile
// (the fraction of runs x tasks above tau); and the sample-efficiency curve (the IQM at each
// evaluation point, normalised by the references' final means). A method that has not run on
// every task is left out with a note saying which tasks it lacks; a missing reference method is
// refused by name. Nothing here names a scenario or a metric.

#include <filesystem>
#include <string>
#include <vector>

#include "framework/core/report_spec.h"
#include "framework/experiments/aggregate_statistics.h"
#include "framework/experiments/report.h"
#include "framework/experiments/results_store.h"

namespace marl {

// One score's runs: per method, per task, each run's normalised score.
struct ScoreRuns {
  NormalisedScore score;
  std::vector<std::string> tasks;    // sorted
  std::vector<std::string> methods;  // those that ran on every task, sorted
  std::vector<TaskScores> scores;    // per method, tasks in the order of `tasks`
  std::vector<std::string> notes;    // methods left out and why
};

// The normalised scores of every finished run (results: read_results_store's rows). Throws
// marl::Error naming a reference method the results lack, a (task, seed) a paired reference
// lacks, or a task where the two references coincide.
ScoreRuns normalised_score_runs(const std::vector<StoredResult>& results, const NormalisedScore& score);

// A point of a method's sample-efficiency curve.
struct CurvePoint {
  std::int64_t train_episode = 0;
  IntervalEstimate iqm;
  int runs = 0;
};

// Every vector below (and runs.methods, runs.scores) lists the methods in the order of their IQM,
// the highest first, ties by name.
struct ScoreAggregates {
  ScoreRuns runs;
  // Per method (runs.methods' order): IQM, median, mean, optimality gap.
  std::vector<std::vector<IntervalEstimate>> aggregates;
  // probability[x][y]: P(method x > method y); the diagonal is left at NaN.
  std::vector<std::vector<IntervalEstimate>> probability;
  std::vector<double> taus;
  std::vector<std::vector<IntervalEstimate>> profiles;  // per method, per tau
  std::vector<std::vector<CurvePoint>> curves;          // per method, evaluation points every task holds
};

// Every aggregate of one score. `curves`: read_evaluation_curves(store, score.metric).
ScoreAggregates compute_aggregates(const std::vector<StoredResult>& results, const std::vector<StoredCurve>& curves,
                                   const NormalisedScore& score, const AggregateSettings& settings);

// The aggregate table, the probabilities of improvement and the profile at tau = 0, 0.25, ...,
// 1 in `format`; Csv gives the whole profile and the curves too. `settings` is named in the text.
std::string render_aggregates(const std::vector<ScoreAggregates>& aggregates, const AggregateSettings& settings,
                              ReportFormat format);

// aggregates.csv, probability_of_improvement.csv, performance_profile.csv and
// sample_efficiency.csv in `folder` (created), the files scripts/plot.py aggregate draws.
void write_aggregate_files(const std::vector<ScoreAggregates>& aggregates, const std::filesystem::path& folder);

}  // namespace marl
