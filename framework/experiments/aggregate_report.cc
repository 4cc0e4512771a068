#include "framework/experiments/aggregate_report.h"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <map>
#include <set>
#include <type_traits>

#include "framework/core/error.h"
#include "framework/core/io.h"

namespace marl {
namespace fs = std::filesystem;

namespace {

using Grid = std::vector<std::pair<std::string, std::string>>;

bool is_algo_axis(const std::string& axis) { return axis.rfind("algo.", 0) == 0; }

std::string method_of(const std::string& config, const Grid& grid) {
  std::string method = config;
  for (const auto& [axis, value] : grid)
    if (is_algo_axis(axis)) method += "," + axis + "=" + value;
  return method;
}

std::string task_of(const Grid& grid) {
  std::string task;
  for (const auto& [axis, value] : grid) {
    if (axis == "run.seed" || is_algo_axis(axis)) continue;
    if (!task.empty()) task += ',';
    task += axis + "=" + value;
  }
  return task.empty() ? "default" : task;
}

// The final means of one metric: method -> task -> seed -> values (one per run, normally).
using FinalMeans = std::map<std::string, std::map<std::string, std::map<std::int64_t, std::vector<double>>>>;

double mean_of(const std::vector<double>& values) {
  double sum = 0.0;
  for (double v : values) sum += v;
  return sum / static_cast<double>(values.size());
}

// The normalisation of one score: each reference's value for a task and seed.
class References {
 public:
  References(const FinalMeans& means, const NormalisedScore& score) : means_(means), score_(score) {
    std::vector<std::string> missing;
    for (const std::string& method : {score.zero_method, score.one_method})
      if (!method.empty() && !means.count(method)) missing.push_back(method);
    if (!missing.empty()) {
      std::string present;
      for (const auto& [method, tasks] : means) present += (present.empty() ? "" : ", ") + method;
      throw Error(fmt::format("score \"{}\": the reference method(s) {} have no finished run with metric {} (methods "
                              "present: {}); a sweep's [[report.scores]] may name others or fixed values",
                              score.name, fmt::join(missing, ", "), score.metric, present.empty() ? "none" : present));
    }
  }

  // (x - zero) / (one - zero) for a run of `task` and `seed`.
  double normalise(double x, const std::string& task, std::int64_t seed) const {
    const double zero = value(score_.zero_method, score_.zero_value, task, seed);
    const double one = value(score_.one_method, score_.one_value, task, seed);
    if (one == zero)
      throw Error(fmt::format("score \"{}\": on task {}{} the references {} and {} both give {} (the normalised score is "
                              "undefined)",
                              score_.name, task, score_.pair_by_seed ? fmt::format(", seed {}", seed) : "",
                              name(score_.zero_method, score_.zero_value), name(score_.one_method, score_.one_value),
                              zero));
    return (x - zero) / (one - zero);
  }

 private:
  static std::string name(const std::string& method, double value) {
    return method.empty() ? fmt::format("{}", value) : method;
  }

  double value(const std::string& method, double fixed, const std::string& task, std::int64_t seed) const {
    if (method.empty()) return fixed;
    const auto& tasks = means_.at(method);
    const auto found = tasks.find(task);
    if (found == tasks.end())
      throw Error(fmt::format("score \"{}\": the reference method {} has no finished run on task {}", score_.name, method,
                              task));
    if (!score_.pair_by_seed) {
      std::vector<double> all;
      for (const auto& [s, values] : found->second) all.insert(all.end(), values.begin(), values.end());
      return mean_of(all);
    }
    const auto run = found->second.find(seed);
    if (run == found->second.end())
      throw Error(fmt::format("score \"{}\": the reference method {} has no finished run on task {} with run.seed {} "
                              "(pair_by_seed: each run is normalised by the references' runs of its own seed)",
                              score_.name, method, task, seed));
    return mean_of(run->second);
  }

  const FinalMeans& means_;
  const NormalisedScore& score_;
};

FinalMeans final_means(const std::vector<StoredResult>& results, const std::string& metric) {
  FinalMeans means;
  for (const auto& r : results)
    if (r.metric == metric && !std::isnan(r.mean)) means[method_of(r.config, r.grid)][task_of(r.grid)][r.seed].push_back(r.mean);
  return means;
}

std::string cell(const IntervalEstimate& e, int decimals = 2) {
  if (std::isnan(e.estimate)) return "-";
  return fmt::format("{:.{}f} [{:.{}f}, {:.{}f}]", e.estimate, decimals, e.low, decimals, e.high, decimals);
}

const char* const kStatisticNames[] = {"IQM", "median", "mean", "optimality gap"};
// The taus of the printed performance profile (the files hold the whole curve).
constexpr double kShownTaus[] = {0.0, 0.25, 0.5, 0.75, 1.0};

std::vector<double> four_aggregates(const TaskScores& s) {
  return {aggregate_iqm(s), aggregate_median(s), aggregate_mean(s), aggregate_optimality_gap(s, 1.0)};
}

BootstrapSettings bootstrap(const AggregateSettings& settings, int resamples, const std::string& stream) {
  return {resamples, settings.confidence, bootstrap_stream_seed(static_cast<std::uint64_t>(settings.seed), stream)};
}

}  // namespace

namespace {

ScoreRuns normalised_score_runs(const FinalMeans& means, const References& references, const NormalisedScore& score) {
  ScoreRuns out;
  out.score = score;
  std::set<std::string> tasks;
  for (const auto& [method, by_task] : means)
    for (const auto& [task, seeds] : by_task) tasks.insert(task);
  out.tasks.assign(tasks.begin(), tasks.end());
  for (const auto& [method, by_task] : means) {
    std::vector<std::string> lacking;
    for (const auto& task : out.tasks)
      if (!by_task.count(task)) lacking.push_back(task);
    if (!lacking.empty()) {
      out.notes.push_back(fmt::format("{} is left out: no finished run on {}", method, fmt::join(lacking, "; ")));
      continue;
    }
    TaskScores scores;
    for (const auto& task : out.tasks) {
      std::vector<double> runs;
      for (const auto& [seed, values] : by_task.at(task))
        for (double v : values) runs.push_back(references.normalise(v, task, seed));
      scores.by_task.push_back(std::move(runs));
    }
    out.methods.push_back(method);
    out.scores.push_back(std::move(scores));
  }
  return out;
}

}  // namespace

ScoreRuns normalised_score_runs(const std::vector<StoredResult>& results, const NormalisedScore& score) {
  const FinalMeans means = final_means(results, score.metric);
  return normalised_score_runs(means, References(means, score), score);
}

ScoreAggregates compute_aggregates(const std::vector<StoredResult>& results, const std::vector<StoredCurve>& curves,
                                   const NormalisedScore& score, const AggregateSettings& settings) {
  const FinalMeans means = final_means(results, score.metric);
  const References references(means, score);
  ScoreAggregates out;
  out.runs = normalised_score_runs(means, references, score);
  const ScoreRuns& runs = out.runs;
  const std::size_t methods = runs.methods.size();
  for (std::size_t m = 0; m < methods; ++m)
    out.aggregates.push_back(stratified_bootstrap(runs.scores[m], four_aggregates,
                                                  bootstrap(settings, settings.resamples, score.name + "/aggregates/" + runs.methods[m])));
  out.probability.assign(methods, std::vector<IntervalEstimate>(methods, IntervalEstimate{NAN, NAN, NAN}));
  const PairStatistic improvement = [](const TaskScores& x, const TaskScores& y) {
    return std::vector<double>{probability_of_improvement(x, y)};
  };
  for (std::size_t x = 0; x < methods; ++x)
    for (std::size_t y = 0; y < methods; ++y)
      if (x != y)
        out.probability[x][y] = stratified_bootstrap(runs.scores[x], runs.scores[y], improvement,
                                                     bootstrap(settings, settings.resamples, score.name + "/improvement/" +
                                                                                                 runs.methods[x] + ">" + runs.methods[y]))
                                    .front();
  // The profile's taus span every method's scores and [0, 1].
  double low = 0.0, high = 1.0;
  for (const auto& s : runs.scores)
    for (double v : s.all()) {
      low = std::min(low, v);
      high = std::max(high, v);
    }
  for (int k = 0; k < settings.profile_points; ++k)
    out.taus.push_back(low + (high - low) * k / (settings.profile_points - 1));
  // The taus the printed table shows (kShownTaus) are on the curve exactly.
  out.taus.insert(out.taus.end(), std::begin(kShownTaus), std::end(kShownTaus));
  std::sort(out.taus.begin(), out.taus.end());
  out.taus.erase(std::unique(out.taus.begin(), out.taus.end()), out.taus.end());
  const std::vector<double> taus = out.taus;
  const ScoreStatistic profile = [taus](const TaskScores& s) {
    std::vector<double> fractions;
    for (double tau : taus) fractions.push_back(score_distribution(s, tau));
    return fractions;
  };
  for (std::size_t m = 0; m < methods; ++m)
    out.profiles.push_back(stratified_bootstrap(runs.scores[m], profile,
                                                bootstrap(settings, settings.curve_resamples, score.name + "/profile/" + runs.methods[m])));
  // Sample efficiency: each run's evaluation means, normalised as its final one is (the
  // references' final means), at the evaluation points every task of the method holds.
  const std::map<std::string, std::size_t> task_index = [&] {
    std::map<std::string, std::size_t> index;
    for (std::size_t t = 0; t < runs.tasks.size(); ++t) index[runs.tasks[t]] = t;
    return index;
  }();
  out.curves.resize(methods);
  for (std::size_t m = 0; m < methods; ++m) {
    std::map<std::int64_t, TaskScores> by_point;  // train_episode -> scores
    for (const auto& curve : curves) {
      if (method_of(curve.config, curve.grid) != runs.methods[m]) continue;
      const auto task = task_index.find(task_of(curve.grid));
      if (task == task_index.end()) continue;
      for (const auto& [episode, mean] : curve.points) {
        TaskScores& point = by_point[episode];
        point.by_task.resize(runs.tasks.size());
        point.by_task[task->second].push_back(references.normalise(mean, task->first, curve.seed));
      }
    }
    for (const auto& [episode, point] : by_point) {
      if (std::any_of(point.by_task.begin(), point.by_task.end(), [](const auto& r) { return r.empty(); })) continue;
      const auto iqm = stratified_bootstrap(point, [](const TaskScores& s) { return std::vector<double>{aggregate_iqm(s)}; },
                                            bootstrap(settings, settings.curve_resamples,
                                                      fmt::format("{}/curve/{}/{}", score.name, runs.methods[m], episode)));
      out.curves[m].push_back({episode, iqm.front(), static_cast<int>(point.score_count())});
    }
  }
  // Methods in the order of their IQM, the highest first (the ranking), ties by name.
  std::vector<std::size_t> order(methods);
  for (std::size_t m = 0; m < methods; ++m) order[m] = m;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return out.aggregates[a][0].estimate > out.aggregates[b][0].estimate; });
  auto permuted = [&](const auto& values) {
    std::remove_cvref_t<decltype(values)> result;
    for (std::size_t m : order) result.push_back(values[m]);
    return result;
  };
  out.runs.methods = permuted(out.runs.methods);
  out.runs.scores = permuted(out.runs.scores);
  out.aggregates = permuted(out.aggregates);
  out.profiles = permuted(out.profiles);
  out.curves = permuted(out.curves);
  std::vector<std::vector<IntervalEstimate>> probability = permuted(out.probability);
  for (auto& row : probability) row = permuted(row);
  out.probability = std::move(probability);
  return out;
}

std::string render_aggregates(const std::vector<ScoreAggregates>& aggregates, const AggregateSettings& settings,
                              ReportFormat format) {
  std::string out;
  const std::string interval = fmt::format("{:.0f}% stratified bootstrap intervals (strata: tasks)", 100 * settings.confidence);
  for (const auto& a : aggregates) {
    const ScoreRuns& runs = a.runs;
    const NormalisedScore& score = runs.score;
    auto reference = [](const std::string& method, double value) {
      return method.empty() ? fmt::format("{}", value) : method;
    };
    const bool as_it_is = score.zero_method.empty() && score.one_method.empty() && score.zero_value == 0.0 &&
                          score.one_value == 1.0;
    const std::string normalisation =
        as_it_is ? "as it is"
                 : fmt::format("{} = 0, {} = 1{}", reference(score.zero_method, score.zero_value),
                               reference(score.one_method, score.one_value), score.pair_by_seed ? ", on each run's seed" : "");
    const std::string title = fmt::format("Aggregate {} ({}), {} task{}, {}, {} resamples", score.name, normalisation,
                                          runs.tasks.size(), runs.tasks.size() == 1 ? "" : "s", interval,
                                          settings.resamples);
    std::vector<std::vector<std::string>> rows;
    for (std::size_t m = 0; m < runs.methods.size(); ++m) {
      std::vector<std::string> row = {runs.methods[m]};
      for (const auto& e : a.aggregates[m]) row.push_back(cell(e));
      row.push_back(std::to_string(runs.scores[m].score_count()));
      rows.push_back(std::move(row));
    }
    if (format == ReportFormat::Csv) {
      // One estimate per row, the machine-readable layout of aggregates.csv.
      std::vector<std::vector<std::string>> long_rows;
      for (std::size_t m = 0; m < runs.methods.size(); ++m)
        for (std::size_t k = 0; k < a.aggregates[m].size(); ++k) {
          const auto& e = a.aggregates[m][k];
          long_rows.push_back({runs.methods[m], kStatisticNames[k], fmt::format("{:.9g}", e.estimate),
                               fmt::format("{:.9g}", e.low), fmt::format("{:.9g}", e.high),
                               std::to_string(runs.scores[m].score_count())});
        }
      out += render_table(title, {"method", "statistic", "estimate", "low", "high", "runs x tasks"}, long_rows, format);
    } else {
      out += render_table(title, {"method", "IQM", "median", "mean", "optimality gap", "runs x tasks"}, rows, format);
    }
    // P(row > column).
    std::vector<std::string> header = {"P(row > column)"};
    for (const auto& method : runs.methods) header.push_back(method);
    std::vector<std::vector<std::string>> probability_rows;
    for (std::size_t x = 0; x < runs.methods.size(); ++x) {
      std::vector<std::string> row = {runs.methods[x]};
      for (std::size_t y = 0; y < runs.methods.size(); ++y)
        row.push_back(format == ReportFormat::Csv && x != y ? fmt::format("{:.9g} [{:.9g}, {:.9g}]", a.probability[x][y].estimate,
                                                                          a.probability[x][y].low, a.probability[x][y].high)
                                                            : cell(a.probability[x][y]));
      probability_rows.push_back(std::move(row));
    }
    out += render_table(fmt::format("Probability of improvement, {}: P(row > column), {}", score.name, interval), header,
                        probability_rows, format);
    // The performance profile at a few taus (the whole curve is in performance_profile.csv).
    std::vector<std::string> profile_header = {"method"};
    std::vector<std::size_t> shown;
    for (double tau : kShownTaus) {
      shown.push_back(static_cast<std::size_t>(std::find(a.taus.begin(), a.taus.end(), tau) - a.taus.begin()));
      profile_header.push_back(fmt::format("tau = {:.2f}", tau));
    }
    std::vector<std::vector<std::string>> profile_rows;
    for (std::size_t m = 0; m < runs.methods.size(); ++m) {
      std::vector<std::string> row = {runs.methods[m]};
      for (std::size_t k : shown) row.push_back(cell(a.profiles[m][k]));
      profile_rows.push_back(std::move(row));
    }
    out += render_table(fmt::format("Performance profile, {}: the fraction of runs x tasks scoring above tau, {}, {} resamples",
                                    score.name, interval, settings.curve_resamples),
                        profile_header, profile_rows, format);
    if (!runs.notes.empty()) {
      for (const auto& note : runs.notes) out += "note: " + note + "\n";
      out += "\n";
    }
  }
  return out;
}

void write_aggregate_files(const std::vector<ScoreAggregates>& aggregates, const fs::path& folder) {
  fs::create_directories(folder);
  std::string summary = "score,method,statistic,estimate,low,high,runs_x_tasks\n";
  std::string improvement = "score,method_x,method_y,probability,low,high\n";
  std::string profile = "score,method,tau,fraction,low,high\n";
  std::string curve = "score,method,train_episode,iqm,low,high,runs_x_tasks\n";
  // Names and titles may hold commas.
  const auto& q = csv_field;
  for (const auto& a : aggregates) {
    const ScoreRuns& runs = a.runs;
    const std::string score = q(runs.score.name);
    for (std::size_t m = 0; m < runs.methods.size(); ++m) {
      const std::string method = q(runs.methods[m]);
      for (std::size_t k = 0; k < a.aggregates[m].size(); ++k) {
        const auto& e = a.aggregates[m][k];
        summary += fmt::format("{},{},{},{:.17g},{:.17g},{:.17g},{}\n", score, method, kStatisticNames[k], e.estimate, e.low,
                               e.high, runs.scores[m].score_count());
      }
      for (std::size_t y = 0; y < runs.methods.size(); ++y)
        if (y != m) {
          const auto& e = a.probability[m][y];
          improvement += fmt::format("{},{},{},{:.17g},{:.17g},{:.17g}\n", score, method, q(runs.methods[y]), e.estimate,
                                     e.low, e.high);
        }
      for (std::size_t k = 0; k < a.taus.size(); ++k) {
        const auto& e = a.profiles[m][k];
        profile += fmt::format("{},{},{:.17g},{:.17g},{:.17g},{:.17g}\n", score, method, a.taus[k], e.estimate, e.low, e.high);
      }
      for (const auto& point : a.curves[m])
        curve += fmt::format("{},{},{},{:.17g},{:.17g},{:.17g},{}\n", score, method, point.train_episode,
                             point.iqm.estimate, point.iqm.low, point.iqm.high, point.runs);
    }
  }
  write_file_atomically(folder / "aggregates.csv", summary);
  write_file_atomically(folder / "probability_of_improvement.csv", improvement);
  write_file_atomically(folder / "performance_profile.csv", profile);
  write_file_atomically(folder / "sample_efficiency.csv", curve);
}

}  // namespace marl
