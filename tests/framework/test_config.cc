// Config parsing, validation and composition: every error path names the file, the line, the
// key and what is allowed.

#include <cmath>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "framework/config/bound_schema.h"
#include "framework/config/loader.h"
#include "framework/config/params.h"
#include "framework/train/experiment.h"
#include "tests/framework/test_helpers.h"

namespace marl::config {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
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

// A retired key loads only at its old default (as files of its time wrote it) and is then dropped
// from the resolved values; another value is refused with the file, the line and what to write
// instead; it is never suggested for a typo.
TEST(Config, RetiredKeyAcceptsOnlyItsOldDefaultAndIsDropped) {
  Schema schema = example_schema();
  schema.push_back(param_string("channel.g1_name", "", "").retired("set channel.g1 instead"));
  const Params params = validate_text("[channel]\ng1_name = \"\"\ng1 = 20\n", schema);
  EXPECT_DOUBLE_EQ(params.get_real("channel.g1"), 20.0);
  EXPECT_FALSE(params.values().at("channel").as_table().count("g1_name"));
  EXPECT_FALSE(validate_text("", schema).values().at("channel").as_table().count("g1_name"));
  const std::string message = error_of([&] { validate_text("[channel]\ng1_name = \"wall\"\n", schema); });
  EXPECT_THAT(message, HasSubstr("test.toml:2"));
  EXPECT_THAT(message, HasSubstr("scenario.channel.g1_name is retired"));
  EXPECT_THAT(message, HasSubstr("set channel.g1 instead"));
  const std::string typo = error_of([&] { validate_text("[channel]\ng1_nam = 3\n", schema); });
  EXPECT_THAT(typo, Not(HasSubstr("g1_name")));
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

// A NUL in a string would cut it where it reaches a C string (a layout file name opened a shorter
// path than the one the resolved parameters kept); in a key it cut the error message short.
TEST(Config, ANulInAStringOrAKeyIsRefusedNamingTheLine) {
  const std::string in_string = error_of([] {
    parse_toml_text("[users]\ncount = 3\nlayout_file = \"example.csv\\u0000junk\"\n", "nul.toml");
  });
  EXPECT_THAT(in_string, HasSubstr("nul.toml:3:"));
  EXPECT_THAT(in_string, HasSubstr("a string may not contain a NUL character"));
  const std::string in_key = error_of([] { parse_toml_text("[users]\n\"count\\u0000x\" = 3\n", "nul.toml"); });
  EXPECT_THAT(in_key, HasSubstr("nul.toml:2:"));
  EXPECT_THAT(in_key, HasSubstr("key \"count\\u0000x\" contains a NUL character"));
  // In an array too, and a string without one is kept whole.
  EXPECT_THAT(error_of([] { parse_toml_text("names = [\"a\", \"b\\u0000\"]\n", "nul.toml"); }), HasSubstr("nul.toml:1:"));
  EXPECT_EQ(parse_toml_text("name = \"a\\u0001b\"\n", "ok.toml").at("name").as_string(), std::string("a\x01" "b"));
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

// `marl list` and every run's config.toml show reals as a user writes them (not
// -0.10000000000000001), and the text still reads back to the same double.
TEST(Config, RealsAreWrittenInTheirShortestExactForm) {
  const auto value = [](auto data) {
    Value v;
    v.data = data;
    return v;
  };
  EXPECT_EQ(value(-0.1).to_toml(), "-0.1");
  EXPECT_EQ(value(2.5e-4).to_toml(), "0.00025");
  EXPECT_EQ(value(3.0).to_toml(), "3.0");
  EXPECT_EQ(value(1e300).to_toml(), "1e+300");
  EXPECT_EQ(value(5e-4).to_toml(), "5e-4");
  EXPECT_EQ(value(-1e-7).to_toml(), "-1e-7");
  EXPECT_EQ(value(Array{value(0.3), value(std::int64_t{2})}).to_toml(), "[0.3, 2]");
  const double awkward = 0.1 + 0.2;  // 0.30000000000000004: needs all 17 digits
  Table table;
  table["a"] = value(awkward);
  table["nested"] = value(Table{{"x y", value(std::string("say \"hi\"\n"))}, {"z", value(-0.0)}});
  const std::string text = format_toml_document(table);
  EXPECT_EQ(text, "a = 0.30000000000000004\n\n[nested]\n\"x y\" = \"say \\\"hi\\\"\\n\"\nz = -0.0\n");
  const Table again = parse_toml_text(text, "shortest.toml");
  EXPECT_EQ(std::get<double>(again.at("a").data), awkward);
  EXPECT_EQ(again.at("nested").as_table().at("x y").as_string(), "say \"hi\"\n");
  EXPECT_TRUE(std::signbit(std::get<double>(again.at("nested").as_table().at("z").data)));
}

TEST(Config, ClosestMatch) {
  EXPECT_EQ(closest_match("episods", {"episodes", "eval_every"}), "episodes");
  EXPECT_EQ(closest_match("zzzzzz", {"episodes", "eval_every"}), std::nullopt);
  // Two swapped letters are one typo.
  EXPECT_EQ(closest_match("trian", {"train", "eval", "list"}), "train");
  EXPECT_EQ(closest_match("gmama", {"gamma", "tau"}), "gamma");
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

// A BoundSchema declares each parameter once: the default comes from the member's initial
// value, the allowed values from the declaration, and make() fills every member, nested ones,
// enumerations, "auto" integers and lists of tables included.
struct Inner {
  double rate = 0.25;
};
enum class Shape { round, square };
struct Entry {
  std::string label = "a";
  int weight = 2;
};
struct Bound {
  int count = 3;
  Inner inner;
  Shape shape = Shape::square;
  std::optional<int> threads;
  std::array<double, 2> pair = {1.5, -0.1};
  std::vector<Entry> entries;
};

const BoundSchema<Bound>& bound_example() {
  static const BoundSchema<Bound> bound = [] {
    BoundSchema<Bound> s;
    s.bind("count", &Bound::count, "how many").range(1, 10);
    s.bind("inner.rate", [](Bound& b) -> auto& { return b.inner.rate; }, "a nested member").range(0, 1);
    s.bind_choice("shape", &Bound::shape, {{"round", Shape::round}, {"square", Shape::square}}, "an enumeration");
    s.bind("threads", &Bound::threads, "an integer or auto").at_least(1);
    s.bind("pair", &Bound::pair, "a fixed-length list");
    BoundSchema<Entry> entry;
    entry.bind("label", &Entry::label, "the entry's label");
    entry.bind("weight", &Entry::weight, "the entry's weight").at_least(0);
    s.bind_table_list("entries", &Bound::entries, entry, "[[entries]]");
    return s;
  }();
  return bound;
}

TEST(BoundSchema, DefaultsComeFromTheMembersAndMakeFillsEveryOne) {
  const Schema schema = bound_example().schema();
  ASSERT_EQ(schema.size(), 6u);
  EXPECT_EQ(schema[0].key, "count");
  EXPECT_EQ(schema[0].default_value.as_int(), 3);
  EXPECT_EQ(schema[0].max, 10.0);
  EXPECT_EQ(schema[1].default_value.to_toml(), "0.25");
  EXPECT_EQ(schema[2].default_value.as_string(), "square");
  EXPECT_EQ(schema[2].choices, (std::vector<std::string>{"round", "square"}));
  EXPECT_EQ(schema[3].type, ParamType::IntOrAuto);
  EXPECT_EQ(schema[3].default_value.as_string(), "auto");
  EXPECT_EQ(schema[4].length, 2u);
  EXPECT_EQ(schema[4].default_value.to_toml(), "[1.5, -0.1]");
  EXPECT_EQ(schema[5].type, ParamType::TableList);
  ASSERT_EQ(schema[5].fields.size(), 2u);
  EXPECT_EQ(schema[5].fields[1].default_value.as_int(), 2);

  const Bound defaults = bound_example().make(validate_text("", schema));
  EXPECT_EQ(defaults.count, 3);
  EXPECT_EQ(defaults.shape, Shape::square);
  EXPECT_FALSE(defaults.threads.has_value());
  EXPECT_TRUE(defaults.entries.empty());

  const Bound set = bound_example().make(validate_text(
      "count = 7\ninner.rate = 1.0\nshape = \"round\"\nthreads = 4\npair = [2.0, 3.0]\n"
      "[[entries]]\nlabel = \"b\"\n[[entries]]\nweight = 9\n",
      schema));
  EXPECT_EQ(set.count, 7);
  EXPECT_EQ(set.inner.rate, 1.0);
  EXPECT_EQ(set.shape, Shape::round);
  EXPECT_EQ(set.threads, 4);
  EXPECT_EQ(set.pair, (std::array<double, 2>{2.0, 3.0}));
  ASSERT_EQ(set.entries.size(), 2u);
  EXPECT_EQ(set.entries[0].label, "b");
  EXPECT_EQ(set.entries[0].weight, 2);
  EXPECT_EQ(set.entries[1].label, "a");
  EXPECT_EQ(set.entries[1].weight, 9);

  // The declaration's allowed values hold: a bound key is validated like any other.
  EXPECT_THAT(error_of([&] { validate_text("count = 11\n", schema); }), HasSubstr("count: expected an integer in [1, 10]"));
  EXPECT_THAT(error_of([&] { validate_text("shape = \"oval\"\n", schema); }), HasSubstr("one of \"round\", \"square\""));
  EXPECT_THAT(error_of([&] { validate_text("pair = [1.0]\n", schema); }), HasSubstr("pair"));
}

TEST(BoundSchema, AnEnumerationWhoseInitialValueIsNoChoiceIsRefused) {
  BoundSchema<Bound> s;
  EXPECT_THROW(s.bind_choice("shape", &Bound::shape, {{"round", Shape::round}}, "square is missing"), std::logic_error);
}

}  // namespace
}  // namespace marl::config
