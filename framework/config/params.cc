#include "framework/config/params.h"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <map>
#include <set>

#include "framework/core/error.h"

namespace marl::config {

std::string to_string(ParamType type) {
  switch (type) {
    case ParamType::Bool: return "bool";
    case ParamType::Int: return "int";
    case ParamType::Real: return "real";
    case ParamType::String: return "string";
    case ParamType::IntOrAuto: return "int|\"auto\"";
    case ParamType::IntList: return "int[]";
    case ParamType::RealList: return "real[]";
    case ParamType::StringList: return "string[]";
    case ParamType::RealMatrix: return "real[][]";
    case ParamType::TableList: return "table[]";
  }
  return "?";
}

namespace {

std::string format_number(double x) {
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  return fmt::format("{}", x);
}

std::string range_text(const ParamSpec& spec) {
  if (!spec.min && !spec.max) return "";
  if (spec.min && spec.max)
    return fmt::format(" in {}{}, {}]", spec.min_exclusive ? "(" : "[", format_number(*spec.min),
                       format_number(*spec.max));
  if (spec.min) return fmt::format(" {} {}", spec.min_exclusive ? ">" : ">=", format_number(*spec.min));
  return fmt::format(" <= {}", format_number(*spec.max));
}

std::string quoted_choices(const std::vector<std::string>& choices) {
  std::string text;
  for (std::size_t i = 0; i < choices.size(); ++i) {
    if (i) text += ", ";
    text += "\"" + choices[i] + "\"";
  }
  return text;
}

Value make_value(auto data) {
  Value value;
  value.data = std::move(data);
  value.origin = {"default", 0, 0};
  return value;
}

template <typename T>
Value make_array(const std::vector<T>& items) {
  Array array;
  for (const auto& item : items) {
    if constexpr (std::is_same_v<T, std::vector<double>>) array.push_back(make_array(item));
    else array.push_back(make_value(item));
  }
  return make_value(std::move(array));
}

ParamSpec make_spec(std::string key, ParamType type, Value default_value, std::string help) {
  ParamSpec spec;
  spec.key = std::move(key);
  spec.type = type;
  spec.default_value = std::move(default_value);
  spec.help = std::move(help);
  return spec;
}

}  // namespace

std::string ParamSpec::describe_allowed() const {
  const std::string range = range_text(*this);
  const std::string count = length ? fmt::format("{} ", *length) : "";
  switch (type) {
    case ParamType::Bool: return "true or false";
    case ParamType::Int: return "an integer" + range;
    case ParamType::Real: return "a real number" + range;
    case ParamType::String:
      return choices.empty() ? "a string" : "one of " + quoted_choices(choices);
    case ParamType::IntOrAuto: return "\"auto\" or an integer" + range;
    case ParamType::IntList: return "an array of " + count + "integers" + range;
    case ParamType::RealList: return "an array of " + count + "real numbers" + range;
    case ParamType::StringList:
      return "an array of " + count + "strings" + (choices.empty() ? "" : ", each one of " + quoted_choices(choices));
    case ParamType::RealMatrix:
      return "an array of arrays of " + (length ? fmt::format("{} ", *length) : std::string()) + "real numbers" + range;
    case ParamType::TableList: {
      std::string keys;
      for (const auto& field : fields) keys += (keys.empty() ? "" : ", ") + field.key;
      return "an array of tables with keys " + keys;
    }
  }
  return "";
}

ParamSpec param_bool(std::string key, bool default_value, std::string help) {
  return make_spec(std::move(key), ParamType::Bool, make_value(default_value), std::move(help));
}
ParamSpec param_int(std::string key, std::int64_t default_value, std::string help) {
  return make_spec(std::move(key), ParamType::Int, make_value(default_value), std::move(help));
}
ParamSpec param_real(std::string key, double default_value, std::string help) {
  return make_spec(std::move(key), ParamType::Real, make_value(default_value), std::move(help));
}
ParamSpec param_string(std::string key, std::string default_value, std::string help) {
  return make_spec(std::move(key), ParamType::String, make_value(std::move(default_value)), std::move(help));
}
ParamSpec param_int_or_auto(std::string key, std::string help) {
  return make_spec(std::move(key), ParamType::IntOrAuto, make_value(std::string("auto")), std::move(help));
}
ParamSpec param_int_list(std::string key, std::vector<std::int64_t> default_value, std::string help) {
  return make_spec(std::move(key), ParamType::IntList, make_array(default_value), std::move(help));
}
ParamSpec param_real_list(std::string key, std::vector<double> default_value, std::string help) {
  return make_spec(std::move(key), ParamType::RealList, make_array(default_value), std::move(help));
}
ParamSpec param_string_list(std::string key, std::vector<std::string> default_value, std::string help) {
  return make_spec(std::move(key), ParamType::StringList, make_array(default_value), std::move(help));
}
ParamSpec param_real_matrix(std::string key, std::vector<std::vector<double>> default_value, std::string help) {
  return make_spec(std::move(key), ParamType::RealMatrix, make_array(default_value), std::move(help));
}
ParamSpec param_table_list(std::string key, std::vector<ParamSpec> fields, std::string help) {
  ParamSpec spec = make_spec(std::move(key), ParamType::TableList, make_value(Array{}), std::move(help));
  spec.fields = std::move(fields);
  return spec;
}

std::optional<std::string> closest_match(const std::string& word, const std::vector<std::string>& candidates) {
  // Edit distance with adjacent transpositions (optimal string alignment): "trian" is one
  // edit from "train", as a typist sees it.
  auto distance = [](const std::string& a, const std::string& b) {
    std::vector<std::size_t> before(b.size() + 1), previous(b.size() + 1), current(b.size() + 1);
    for (std::size_t j = 0; j <= b.size(); ++j) previous[j] = j;
    for (std::size_t i = 1; i <= a.size(); ++i) {
      current[0] = i;
      for (std::size_t j = 1; j <= b.size(); ++j) {
        const std::size_t substitution = previous[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1);
        current[j] = std::min({previous[j] + 1, current[j - 1] + 1, substitution});
        if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
          current[j] = std::min(current[j], before[j - 2] + 1);
      }
      std::swap(before, previous);
      std::swap(previous, current);
    }
    return previous[b.size()];
  };
  std::optional<std::string> best;
  std::size_t best_distance = 0;
  for (const auto& candidate : candidates) {
    const std::size_t d = distance(word, candidate);
    if (!best || d < best_distance) {
      best = candidate;
      best_distance = d;
    }
  }
  // A likely typo: at most a third of the word's letters (at least 1, at most 3) differ.
  const std::size_t allowed = std::clamp<std::size_t>(word.size() / 3, 1, 3);
  if (best && best_distance <= allowed) return best;
  return std::nullopt;
}

namespace {

struct Problem {
  Origin origin;          // for ordering
  std::string formatted;  // the complete message, starting with its location
};

class Validator {
 public:
  Validator(std::string section, const Schema& schema) : section_(std::move(section)), schema_(schema) {
    for (const auto& spec : schema_) {
      by_key_[spec.key] = &spec;
      // Every proper prefix of a dotted key is a table of parameters.
      for (std::size_t dot = spec.key.find('.'); dot != std::string::npos; dot = spec.key.find('.', dot + 1))
        tables_.insert(spec.key.substr(0, dot));
    }
  }

  Table run(const Table& input, const std::vector<std::string>& ignored_keys) {
    Table output;
    walk(input, "", output, ignored_keys);
    for (const auto& spec : schema_)
      if (!provided_.count(spec.key) && spec.retired_for.empty()) set_path(output, spec.key, spec.default_value);
    if (!problems_.empty()) {
      // Report the first problem in file order; the user fixes one at a time.
      std::stable_sort(problems_.begin(), problems_.end(), [](const Problem& a, const Problem& b) {
        if (a.origin.source != b.origin.source) return a.origin.source < b.origin.source;
        return a.origin.line < b.origin.line;
      });
      std::string message = problems_.front().formatted;
      if (problems_.size() > 1) message += fmt::format(" (and {} more problem{} in this config)", problems_.size() - 1, problems_.size() > 2 ? "s" : "");
      throw Error(message);
    }
    return output;
  }

 private:
  std::string full(const std::string& key) const { return section_.empty() ? key : section_ + "." + key; }

  void walk(const Table& input, const std::string& prefix, Table& output, const std::vector<std::string>& ignored) {
    for (const auto& [name, value] : input) {
      const std::string key = prefix.empty() ? name : prefix + "." + name;
      if (prefix.empty() && std::find(ignored.begin(), ignored.end(), name) != ignored.end()) continue;
      if (auto found = by_key_.find(key); found != by_key_.end()) {
        provided_.insert(key);
        if (!found->second->retired_for.empty()) {
          check_retired(*found->second, value);
          continue;
        }
        if (auto checked = check(*found->second, value)) set_path(output, key, *checked);
      } else if (tables_.count(key)) {
        if (!value.is_table()) {
          report(value.origin, fmt::format("{} is a table of parameters (write [{}] or {}.<key> = ...), got {}",
                                           full(key), full(key), full(key), value.type_name()));
          continue;
        }
        walk(value.as_table(), key, output, ignored);
      } else {
        report_unknown(key, value);
      }
    }
  }

  // A retired key: its old default (what files of its time wrote) is dropped, anything else refused.
  void check_retired(const ParamSpec& spec, const Value& value) {
    if (value.to_toml() == spec.default_value.to_toml()) return;
    report(value.origin, fmt::format("{} is retired and read by nothing (only its old default {} is accepted, as older "
                                     "files wrote it): {}",
                                     full(spec.key), spec.default_value.to_toml(), spec.retired_for));
  }

  void report_unknown(const std::string& key, const Value& value) {
    std::vector<std::string> candidates;
    for (const auto& spec : schema_)
      if (spec.retired_for.empty()) candidates.push_back(spec.key);
    for (const auto& table : tables_) candidates.push_back(table);
    std::string message = fmt::format("unknown key '{}'", full(key));
    if (auto suggestion = closest_match(key, candidates)) message += fmt::format(" (did you mean '{}'?)", full(*suggestion));
    // List the keys allowed next to the unknown one.
    const auto dot = key.rfind('.');
    const std::string parent = dot == std::string::npos ? "" : key.substr(0, dot);
    std::vector<std::string> siblings;
    for (const auto& spec : schema_) {
      if (!spec.retired_for.empty()) continue;
      const auto spec_dot = spec.key.rfind('.');
      const std::string spec_parent = spec_dot == std::string::npos ? "" : spec.key.substr(0, spec_dot);
      if (spec_parent == parent) siblings.push_back(spec.key.substr(spec_dot == std::string::npos ? 0 : spec_dot + 1));
    }
    for (const auto& table : tables_) {
      const auto table_dot = table.rfind('.');
      const std::string table_parent = table_dot == std::string::npos ? "" : table.substr(0, table_dot);
      if (table_parent == parent) siblings.push_back(table.substr(table_dot == std::string::npos ? 0 : table_dot + 1) + ".*");
    }
    const std::string where = parent.empty() ? (section_.empty() ? "at the top level" : "in [" + section_ + "]")
                                             : "in [" + full(parent) + "]";
    if (siblings.empty()) {
      message += fmt::format("; [{}] takes no parameters", section_);
    } else {
      std::string list;
      for (const auto& s : siblings) list += (list.empty() ? "" : ", ") + s;
      message += fmt::format("; allowed {}: {}", where, list);
    }
    report(value.origin, message);
  }

  void report(const Origin& origin, const std::string& message) {
    problems_.push_back({origin, origin.describe() + ": " + message});
  }

  bool number_in_range(const ParamSpec& spec, double x) const {
    if (!std::isfinite(x)) return false;
    if (spec.min && (spec.min_exclusive ? x <= *spec.min : x < *spec.min)) return false;
    if (spec.max && x > *spec.max) return false;
    return true;
  }

  void mismatch(const ParamSpec& spec, const Value& value, const std::string& got) {
    report(value.origin, fmt::format("{}: expected {}, got {}", full(spec.key), spec.describe_allowed(), got));
  }

  // Checks one scalar element; returns the normalised element or nothing after reporting.
  std::optional<Value> check_scalar(const ParamSpec& spec, ParamType element_type, const Value& value) {
    Value result = value;
    switch (element_type) {
      case ParamType::Bool:
        if (!value.is_bool()) return mismatch(spec, value, value.type_name() + " " + value.to_toml()), std::nullopt;
        return result;
      case ParamType::Int:
        if (!value.is_int()) return mismatch(spec, value, value.type_name() + " " + value.to_toml()), std::nullopt;
        if (!number_in_range(spec, static_cast<double>(value.as_int())))
          return mismatch(spec, value, value.to_toml()), std::nullopt;
        return result;
      case ParamType::Real:
        if (!value.is_number()) return mismatch(spec, value, value.type_name() + " " + value.to_toml()), std::nullopt;
        if (!number_in_range(spec, value.as_real())) return mismatch(spec, value, value.to_toml()), std::nullopt;
        result.data = value.as_real();
        return result;
      case ParamType::String:
        if (!value.is_string()) return mismatch(spec, value, value.type_name() + " " + value.to_toml()), std::nullopt;
        if (!spec.choices.empty() &&
            std::find(spec.choices.begin(), spec.choices.end(), value.as_string()) == spec.choices.end()) {
          std::string got = value.to_toml();
          if (auto suggestion = closest_match(value.as_string(), spec.choices))
            got += " (did you mean \"" + *suggestion + "\"?)";
          return mismatch(spec, value, got), std::nullopt;
        }
        return result;
      default:
        return std::nullopt;
    }
  }

  std::optional<Value> check_list(const ParamSpec& spec, ParamType element_type, const Value& value,
                                  std::optional<std::size_t> length) {
    if (!value.is_array()) return mismatch(spec, value, value.type_name() + " " + value.to_toml()), std::nullopt;
    if (length && value.as_array().size() != *length)
      return mismatch(spec, value, fmt::format("{} elements", value.as_array().size())), std::nullopt;
    Value result = value;
    Array& items = result.as_array();
    for (auto& item : items) {
      auto checked = check_scalar(spec, element_type, item);
      if (!checked) return std::nullopt;
      item = *checked;
    }
    return result;
  }

  std::optional<Value> check(const ParamSpec& spec, const Value& value) {
    switch (spec.type) {
      case ParamType::Bool:
      case ParamType::Int:
      case ParamType::Real:
      case ParamType::String:
        return check_scalar(spec, spec.type, value);
      case ParamType::IntOrAuto:
        if (value.is_string() && value.as_string() == "auto") return value;
        if (value.is_int() && number_in_range(spec, static_cast<double>(value.as_int()))) return value;
        return mismatch(spec, value, value.to_toml()), std::nullopt;
      case ParamType::IntList: return check_list(spec, ParamType::Int, value, spec.length);
      case ParamType::RealList: return check_list(spec, ParamType::Real, value, spec.length);
      case ParamType::StringList: return check_list(spec, ParamType::String, value, spec.length);
      case ParamType::RealMatrix: {
        if (!value.is_array()) return mismatch(spec, value, value.type_name() + " " + value.to_toml()), std::nullopt;
        Value result = value;
        for (auto& row : result.as_array()) {
          auto checked = check_list(spec, ParamType::Real, row, spec.length);
          if (!checked) return std::nullopt;
          row = *checked;
        }
        return result;
      }
      case ParamType::TableList: {
        if (!value.is_array()) return mismatch(spec, value, value.type_name()), std::nullopt;
        Value result = value;
        auto& entries = result.as_array();
        for (std::size_t i = 0; i < entries.size(); ++i) {
          if (!entries[i].is_table()) return mismatch(spec, entries[i], "an array element that is " + entries[i].type_name()), std::nullopt;
          try {
            Params entry = validate_section(fmt::format("{}[{}]", full(spec.key), i), spec.fields, entries[i].as_table());
            const Origin origin = entries[i].origin;
            entries[i].data = entry.values();
            entries[i].origin = origin;
          } catch (const Error& error) {
            // The nested message already starts with its own location.
            problems_.push_back({entries[i].origin, error.what()});
            return std::nullopt;
          }
        }
        return result;
      }
    }
    return std::nullopt;
  }

  static void set_path(Table& table, const std::string& key, const Value& value) {
    Table* current = &table;
    std::size_t start = 0;
    for (std::size_t dot = key.find('.'); dot != std::string::npos; dot = key.find('.', start)) {
      Value& child = (*current)[key.substr(start, dot - start)];
      if (!child.is_table()) child.data = Table{};
      current = &child.as_table();
      start = dot + 1;
    }
    (*current)[key.substr(start)] = value;
  }

  std::string section_;
  const Schema& schema_;
  std::map<std::string, const ParamSpec*> by_key_;
  std::set<std::string> tables_;
  std::set<std::string> provided_;
  std::vector<Problem> problems_;
};

}  // namespace

Params validate_section(const std::string& section, const Schema& schema, const Table& section_table,
                        const std::vector<std::string>& ignored_keys) {
  Validator validator(section, schema);
  Table values = validator.run(section_table, ignored_keys);
  return Params(section, &schema, std::move(values));
}

const Value* Params::find(const std::string& key) const {
  const Table* current = &values_;
  std::size_t start = 0;
  while (true) {
    const std::size_t dot = key.find('.', start);
    const std::string part = key.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    auto found = current->find(part);
    if (found == current->end()) return nullptr;
    if (dot == std::string::npos) return &found->second;
    if (!found->second.is_table()) return nullptr;
    current = &found->second.as_table();
    start = dot + 1;
  }
}

const Value& Params::value(const std::string& key) const {
  const Value* found = find(key);
  if (!found) throw Error("internal error: parameter '" + key + "' of [" + section_ + "] is not declared");
  return *found;
}

const Origin& Params::origin(const std::string& key) const { return value(key).origin; }

void Params::fail(const std::string& key, const std::string& problem) const {
  const Value* found = find(key);
  const std::string where = found ? found->origin.describe() : section_;
  throw Error(where + ": " + (section_.empty() ? key : section_ + "." + key) + ": " + problem);
}

bool Params::get_bool(const std::string& key) const { return value(key).as_bool(); }
std::int64_t Params::get_int(const std::string& key) const { return value(key).as_int(); }
double Params::get_real(const std::string& key) const { return value(key).as_real(); }
const std::string& Params::get_string(const std::string& key) const { return value(key).as_string(); }

std::int64_t Params::get_int_or_auto(const std::string& key, std::int64_t auto_value) const {
  const Value& v = value(key);
  return v.is_string() ? auto_value : v.as_int();
}

std::vector<std::int64_t> Params::get_int_list(const std::string& key) const {
  std::vector<std::int64_t> result;
  for (const auto& item : value(key).as_array()) result.push_back(item.as_int());
  return result;
}
std::vector<double> Params::get_real_list(const std::string& key) const {
  std::vector<double> result;
  for (const auto& item : value(key).as_array()) result.push_back(item.as_real());
  return result;
}
std::vector<std::string> Params::get_string_list(const std::string& key) const {
  std::vector<std::string> result;
  for (const auto& item : value(key).as_array()) result.push_back(item.as_string());
  return result;
}
std::vector<std::vector<double>> Params::get_real_matrix(const std::string& key) const {
  std::vector<std::vector<double>> result;
  for (const auto& row : value(key).as_array()) {
    std::vector<double> values;
    for (const auto& item : row.as_array()) values.push_back(item.as_real());
    result.push_back(std::move(values));
  }
  return result;
}
std::vector<Params> Params::get_table_list(const std::string& key) const {
  const ParamSpec* spec = nullptr;
  if (schema_)
    for (const auto& candidate : *schema_)
      if (candidate.key == key) spec = &candidate;
  if (!spec) throw Error("internal error: '" + key + "' of [" + section_ + "] is not a declared table list");
  std::vector<Params> result;
  const auto& entries = value(key).as_array();
  for (std::size_t i = 0; i < entries.size(); ++i)
    result.emplace_back(fmt::format("{}.{}[{}]", section_, key, i), &spec->fields, entries[i].as_table());
  return result;
}

}  // namespace marl::config
