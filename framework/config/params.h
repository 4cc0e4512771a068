#pragma once
// Declared parameters. Every scenario, algorithm and the trainer declares its parameters once
// (key, type, default, allowed range or choices, help text); validation, defaults, `marl list`
// and the resolved config.toml of a run all come from that one declaration.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "framework/config/value.h"

namespace marl::config {

enum class ParamType {
  Bool,
  Int,
  Real,
  String,      // optionally restricted to `choices`
  IntOrAuto,   // an integer, or the string "auto"
  IntList,
  RealList,
  StringList,
  RealMatrix,  // an array of arrays of reals (rows may have a fixed length: `length`)
  TableList,   // an array of tables, each validated against `fields` ([[name]] in TOML)
};

std::string to_string(ParamType type);

struct ParamSpec {
  std::string key;  // dotted and relative to its section: "channel.g1"
  ParamType type = ParamType::Real;
  Value default_value;                // for lists and TableList: an (often empty) array
  std::optional<double> min, max;     // inclusive bounds on numbers (each element for lists)
  bool min_exclusive = false;         // `min` itself is not allowed
  std::vector<std::string> choices;   // allowed strings (String, StringList)
  std::optional<std::size_t> length;  // exact element count of a list (or of each row of RealMatrix)
  std::string help;
  std::vector<ParamSpec> fields;      // TableList entries
  // Non-empty: a retired key, read by nothing, declared so that files written while it was a
  // parameter (a run folder's config.toml) still load. Only its old default is accepted, and
  // dropped; any other value is refused with this text, which says what to write instead.
  std::string retired_for;

  // Fluent builders used by declarations.
  ParamSpec& range(double low, double high) { min = low; max = high; return *this; }
  ParamSpec& at_least(double low) { min = low; return *this; }
  ParamSpec& above(double low) { min = low; min_exclusive = true; return *this; }
  ParamSpec& at_most(double high) { max = high; return *this; }
  ParamSpec& one_of(std::vector<std::string> allowed) { choices = std::move(allowed); return *this; }
  ParamSpec& with_length(std::size_t n) { length = n; return *this; }
  ParamSpec& with_fields(std::vector<ParamSpec> entry_fields) { fields = std::move(entry_fields); return *this; }
  ParamSpec& retired(std::string instead) { retired_for = std::move(instead); return *this; }

  // "a real number in [0, 1]", "one of \"joint\", \"per_link\"", ... for messages and `marl list`.
  std::string describe_allowed() const;
};

// Builders: param_real("channel.g1", 14.0, "help").range(0, 100).
ParamSpec param_bool(std::string key, bool default_value, std::string help);
ParamSpec param_int(std::string key, std::int64_t default_value, std::string help);
ParamSpec param_real(std::string key, double default_value, std::string help);
ParamSpec param_string(std::string key, std::string default_value, std::string help);
ParamSpec param_int_or_auto(std::string key, std::string help);  // default "auto"
ParamSpec param_int_list(std::string key, std::vector<std::int64_t> default_value, std::string help);
ParamSpec param_real_list(std::string key, std::vector<double> default_value, std::string help);
ParamSpec param_string_list(std::string key, std::vector<std::string> default_value, std::string help);
ParamSpec param_real_matrix(std::string key, std::vector<std::vector<double>> default_value, std::string help);
ParamSpec param_table_list(std::string key, std::vector<ParamSpec> fields, std::string help);

using Schema = std::vector<ParamSpec>;

// Validated parameters of one section (the scenario, the algorithm, the trainer): every
// declared key present, defaults filled in, types and ranges checked.
class Params {
 public:
  Params() = default;
  Params(std::string section, const Schema* schema, Table values)
      : section_(std::move(section)), schema_(schema), values_(std::move(values)) {}

  bool get_bool(const std::string& key) const;
  std::int64_t get_int(const std::string& key) const;
  double get_real(const std::string& key) const;
  const std::string& get_string(const std::string& key) const;
  // IntOrAuto: the integer, or `auto_value` for "auto".
  std::int64_t get_int_or_auto(const std::string& key, std::int64_t auto_value) const;
  std::vector<std::int64_t> get_int_list(const std::string& key) const;
  std::vector<double> get_real_list(const std::string& key) const;
  std::vector<std::string> get_string_list(const std::string& key) const;
  std::vector<std::vector<double>> get_real_matrix(const std::string& key) const;
  std::vector<Params> get_table_list(const std::string& key) const;

  const Value& value(const std::string& key) const;
  // Where a key was set ("configs/x.toml:12:1", "--set", or "default").
  const Origin& origin(const std::string& key) const;
  // Throws marl::Error "<origin>: <section>.<key>: <problem>", for checks that span several
  // keys and happen after declaration-level validation (a start position outside its region).
  [[noreturn]] void fail(const std::string& key, const std::string& problem) const;

  const std::string& section() const { return section_; }
  const Table& values() const { return values_; }  // nested, as in TOML

 private:
  const Value* find(const std::string& key) const;
  std::string section_;
  const Schema* schema_ = nullptr;
  Table values_;
};

// Validates `section_table` (the contents of e.g. [scenario], without its `name`) against
// `schema`: unknown keys (with a "did you mean"), wrong types, out-of-range values and bad
// choices are errors naming the source, the full key and what is allowed. `ignored_keys` are
// accepted and left out (the section's `name`). Returns the values with defaults filled in.
Params validate_section(const std::string& section, const Schema& schema, const Table& section_table,
                        const std::vector<std::string>& ignored_keys = {});

// The closest candidate to `word` by edit distance, if it is close enough to be a likely typo.
std::optional<std::string> closest_match(const std::string& word, const std::vector<std::string>& candidates);

}  // namespace marl::config
