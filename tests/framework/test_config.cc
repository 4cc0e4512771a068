// Config parsing, validation and composition: every error path names the file, the line, the
// key and what is allowed.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "framework/config/loader.h"
#include "framework/config/params.h"
#include "framework/train/experiment.h"
#include "tests/framework/test_helpers.h"

namespace marl::config {
namespace {

using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;

Schema example_schema() {
  return {
      param_real("channel.g1", 14.0, "wall loss").range(0, 100),
      param_int("users.count", 20, "users").range(1, 40),
      param_string("association.rule", "joint", "rule").one_of({"joint", "per_link"}),
      param_bool("flag", false, "a flag"),
      param_real_list("weights", {1, 2, 3}, "weights").with_length(3),
      param_int_or_auto("threads", "threads").at_least(1),
      param_real_matrix("positions", {}, "positions").with_length(3),
      param_table_list("walls", {param_string("axis", "x", "axis").one_of({"x", "y"}), param_real("at_m", 0, "where")},
                       "walls"),
  };
}

Params validate_text(const std::string& text, const Schema& schema) {
  return validate_section("scenario", schema, parse_toml_text(text, "test.toml"));
}

TEST(Config, DefaultsFillMissingKeys) {
  const Schema schema = example_schema();
  const Params params = validate_text("", schema);
  EXPECT_DOUBLE_EQ(params.get_real("channel.g1"), 14.0);
  EXPECT_EQ(params.get_int("users.count"), 20);
  EXPECT_EQ(params.get_string("association.rule"), "joint");
  EXPECT_EQ(params.get_real_list("weights"), (std::vector<double>{1, 2, 3}));
  EXPECT_EQ(params.get_int_or_auto("threads", 7), 7);
  EXPECT_EQ(params.origin("channel.g1").source, "default");
}

TEST(Config, ValuesAndOriginsAreKept) {
  const Schema schema = example_schema();
  const Params params = validate_text("[channel]\ng1 = 20\n[users]\ncount = 30\n", schema);
  EXPECT_DOUBLE_EQ(params.get_real("channel.g1"), 20.0);  // an integer is accepted for a real
  EXPECT_EQ(params.get_int("users.count"), 30);
  EXPECT_EQ(params.origin("users.count").line, 4);
  EXPECT_EQ(params.origin("users.count").source, "test.toml");
}

TEST(Config, UnknownKeyNamesLineAndSuggests) {
  const Schema schema = example_schema();
  const std::string message = error_of([&] { validate_text("\n[channel]\ng11 = 3\n", schema); });
  EXPECT_THAT(message, HasSubstr("test.toml:3"));
  EXPECT_THAT(message, HasSubstr("unknown key 'scenario.channel.g11'"));
  EXPECT_THAT(message, HasSubstr("did you mean 'scenario.channel.g1'"));
  EXPECT_THAT(message, HasSubstr("allowed in [scenario.channel]: g1"));
}

TEST(Config, UnknownTableIsAnError) {
  const std::string message = error_of([&] { validate_text("[chanel]\ng1 = 3\n", example_schema()); });
  EXPECT_THAT(message, HasSubstr("unknown key 'scenario.chanel'"));
  EXPECT_THAT(message, HasSubstr("did you mean 'scenario.channel'"));
}

TEST(Config, WrongTypeNamesWhatIsAllowed) {
  const std::string message = error_of([&] { validate_text("[users]\ncount = \"many\"\n", example_schema()); });
  EXPECT_THAT(message, HasSubstr("test.toml:2"));
  EXPECT_THAT(message, HasSubstr("scenario.users.count: expected an integer in [1, 40], got a string \"many\""));
  EXPECT_THAT(error_of([&] { validate_text("users.count = 2.5\n", example_schema()); }), HasSubstr("got a real number"));
  EXPECT_THAT(error_of([&] { validate_text("flag = 1\n", example_schema()); }), HasSubstr("expected true or false"));
}

TEST(Config, OutOfRangeIsAnError) {
  const std::string message = error_of([&] { validate_text("users.count = 41\n", example_schema()); });
  EXPECT_THAT(message, HasSubstr("scenario.users.count: expected an integer in [1, 40], got 41"));
  EXPECT_THAT(error_of([&] { validate_text("channel.g1 = -1\n", example_schema()); }), HasSubstr("in [0, 100]"));
  EXPECT_THAT(error_of([&] { validate_text("channel.g1 = nan\n", example_schema()); }), HasSubstr("got nan"));
  EXPECT_THAT(error_of([&] { validate_text("threads = 0\n", example_schema()); }), HasSubstr("\"auto\" or an integer >= 1"));
}

TEST(Config, ChoicesAreChecked) {
  const std::string message = error_of([&] { validate_text("association.rule = \"joint_\"\n", example_schema()); });
  EXPECT_THAT(message, HasSubstr("one of \"joint\", \"per_link\""));
  EXPECT_THAT(message, HasSubstr("did you mean \"joint\""));
}

TEST(Config, ListsAreChecked) {
  EXPECT_THAT(error_of([&] { validate_text("weights = [1, 2]\n", example_schema()); }), HasSubstr("got 2 elements"));
  EXPECT_THAT(error_of([&] { validate_text("weights = [1, \"a\", 3]\n", example_schema()); }), HasSubstr("array of 3 real numbers"));
  EXPECT_THAT(error_of([&] { validate_text("positions = [[1, 2]]\n", example_schema()); }), HasSubstr("got 2 elements"));
  const Params params = validate_text("positions = [[1, 2, 3], [4, 5, 6]]\n", example_schema());
  EXPECT_EQ(params.get_real_matrix("positions")[1][2], 6.0);
}

TEST(Config, TableListsAreValidatedPerEntry) {
  const Schema schema = example_schema();
  const Params params = validate_text("[[walls]]\naxis = \"y\"\nat_m = 3\n[[walls]]\nat_m = 4\n", schema);
  const auto walls = params.get_table_list("walls");
  ASSERT_EQ(walls.size(), 2u);
  EXPECT_EQ(walls[0].get_string("axis"), "y");
  EXPECT_EQ(walls[1].get_string("axis"), "x");  // default inside an entry
  EXPECT_DOUBLE_EQ(walls[1].get_real("at_m"), 4.0);
  const std::string message = error_of([&] { validate_text("[[walls]]\naxis = \"z\"\n", schema); });
  EXPECT_THAT(message, HasSubstr("scenario.walls[0].axis"));
  EXPECT_THAT(message, HasSubstr("test.toml:2"));
  EXPECT_THAT(error_of([&] { validate_text("[[walls]]\nat = 3\n", schema); }), HasSubstr("unknown key 'scenario.walls[0].at'"));
}

TEST(Config, MalformedTomlNamesFileAndLine) {
  const std::string message = error_of([] { parse_toml_text("a = 1\nb = [1, 2\n", "bad.toml"); });
  EXPECT_THAT(message, HasSubstr("bad.toml:"));
  EXPECT_THAT(message, HasSubstr("malformed TOML"));
}

TEST(Config, MissingFileIsAnError) {
  EXPECT_THAT(error_of([] { load_config_file("/nonexistent/marl.toml"); }), HasSubstr("/nonexistent/marl.toml: config file not found"));
}

TEST(Config, ExtendsComposesFilesLaterWins) {
  TempDir dir;
  dir.write("base/base.toml", "[scenario]\nname = \"x\"\nchannel.g1 = 1\nusers.count = 5\n");
  dir.write("mid.toml", "extends = \"base/base.toml\"\n[scenario]\nchannel.g1 = 2\n");
  const auto top = dir.write("top.toml", "extends = [\"mid.toml\"]\n[scenario.users]\ncount = 7\n");
  const Table tree = load_config_file(top.string());
  EXPECT_FALSE(tree.count("extends"));
  const Table& scenario = tree.at("scenario").as_table();
  EXPECT_EQ(scenario.at("name").as_string(), "x");
  EXPECT_DOUBLE_EQ(scenario.at("channel").as_table().at("g1").as_real(), 2.0);
  EXPECT_EQ(scenario.at("users").as_table().at("count").as_int(), 7);
  EXPECT_THAT(scenario.at("channel").as_table().at("g1").origin.source, HasSubstr("mid.toml"));
}

TEST(Config, ExtendsErrors) {
  TempDir dir;
  dir.write("a.toml", "extends = \"b.toml\"\n");
  const auto b = dir.write("b.toml", "extends = \"a.toml\"\n");
  EXPECT_THAT(error_of([&] { load_config_file(b.string()); }), HasSubstr("extends forms a cycle"));
  const auto c = dir.write("c.toml", "extends = \"missing.toml\"\n");
  const std::string missing = error_of([&] { load_config_file(c.string()); });
  EXPECT_THAT(missing, HasSubstr("c.toml:1"));
  EXPECT_THAT(missing, HasSubstr("missing.toml\": file not found"));
  const auto d = dir.write("d.toml", "extends = 3\n");
  EXPECT_THAT(error_of([&] { load_config_file(d.string()); }), HasSubstr("extends: expected a file name"));
}

TEST(Config, SetReadsTomlValues) {
  Table tree;
  apply_overrides(tree, {"a.b=[1,2]", "a.name=\"x\"", "a.word=dqn", "a.flag=true", "a.real=2.5", "c=3"});
  const Table& a = tree.at("a").as_table();
  EXPECT_EQ(a.at("b").as_array().size(), 2u);
  EXPECT_EQ(a.at("name").as_string(), "x");
  EXPECT_EQ(a.at("word").as_string(), "dqn");
  EXPECT_TRUE(a.at("flag").as_bool());
  EXPECT_DOUBLE_EQ(a.at("real").as_real(), 2.5);
  EXPECT_EQ(tree.at("c").as_int(), 3);
  EXPECT_EQ(tree.at("c").origin.source, "--set c=3");
}

TEST(Config, SetOverridesFileValues) {
  Table tree = parse_toml_text("[scenario]\nusers.count = 5\n", "f.toml");
  apply_override(tree, "scenario.users.count=9");
  EXPECT_EQ(tree.at("scenario").as_table().at("users").as_table().at("count").as_int(), 9);
}

TEST(Config, BadSetIsAnError) {
  Table tree = parse_toml_text("x = 1\n", "f.toml");
  EXPECT_THAT(error_of([&] { apply_override(tree, "novalue"); }), HasSubstr("expected key=value"));
  EXPECT_THAT(error_of([&] { apply_override(tree, "=3"); }), HasSubstr("key before '=' is empty"));
  EXPECT_THAT(error_of([&] { apply_override(tree, "a..b=3"); }), HasSubstr("not a valid dotted key"));
  EXPECT_THAT(error_of([&] { apply_override(tree, "a=[1,2"); }), HasSubstr("neither a TOML value"));
  EXPECT_THAT(error_of([&] { apply_override(tree, "a=\"open"); }), HasSubstr("neither a TOML value"));
  EXPECT_THAT(error_of([&] { apply_override(tree, "x.y=3"); }), HasSubstr("'x' is an integer (set at f.toml:1"));
}

TEST(Config, SetErrorsNameTheOption) {
  const Schema schema = example_schema();
  Table tree;
  apply_override(tree, "users.count=99");
  const std::string message = error_of([&] { validate_section("scenario", schema, tree); });
  EXPECT_THAT(message, HasSubstr("--set users.count=99: scenario.users.count"));
}

TEST(Config, ResolvedTreeRoundTripsThroughToml) {
  const Schema schema = example_schema();
  const Params params = validate_text("channel.g1 = 2.5\n[[walls]]\nat_m = 1\n", schema);
  const std::string text = format_toml_document(params.values());
  const Params again = validate_section("scenario", schema, parse_toml_text(text, "resolved.toml"));
  EXPECT_EQ(format_toml_document(again.values()), text);
  EXPECT_DOUBLE_EQ(again.get_real("channel.g1"), 2.5);
}

TEST(Config, ClosestMatch) {
  EXPECT_EQ(closest_match("episods", {"episodes", "eval_every"}), "episodes");
  EXPECT_EQ(closest_match("zzzzzz", {"episodes", "eval_every"}), std::nullopt);
}

TEST(Experiment, ValidatesEveryTable) {
  TempDir dir;
  const auto good = dir.write("good.toml", "[scenario]\nname = \"matrix_game\"\n[algo]\nname = \"random\"\n");
  const Experiment experiment = load_experiment(good.string(), {"trainer.episodes=5"});
  EXPECT_EQ(experiment.run_name, "good");
  EXPECT_EQ(experiment.trainer.episodes, 5);
  EXPECT_EQ(experiment.scenario->name, "matrix_game");

  const auto typo = dir.write("typo.toml", "[trainer]\nepisods = 5\n[scenario]\nname = \"matrix_game\"\n[algo]\nname = \"random\"\n");
  EXPECT_THAT(error_of([&] { load_experiment(typo.string(), {}); }), HasSubstr("did you mean 'trainer.episodes'"));
  const auto top = dir.write("top.toml", "[trainr]\n[scenario]\nname = \"matrix_game\"\n[algo]\nname = \"random\"\n");
  EXPECT_THAT(error_of([&] { load_experiment(top.string(), {}); }), HasSubstr("unknown top-level key 'trainr' (did you mean 'trainer'?)"));
  const auto unknown = dir.write("unknown.toml", "[scenario]\nname = \"matrix_gam\"\n[algo]\nname = \"random\"\n");
  const std::string message = error_of([&] { load_experiment(unknown.string(), {}); });
  EXPECT_THAT(message, HasSubstr("unknown.toml:2"));
  EXPECT_THAT(message, HasSubstr("did you mean 'matrix_game'"));
  const auto no_algo = dir.write("no_algo.toml", "[scenario]\nname = \"matrix_game\"\n");
  EXPECT_THAT(error_of([&] { load_experiment(no_algo.string(), {}); }), HasSubstr("missing [algo] table"));
  EXPECT_THAT(error_of([&] { load_experiment(good.string(), {"algo.lr=3"}); }), HasSubstr("[algo] takes no parameters"));
}

}  // namespace
}  // namespace marl::config
