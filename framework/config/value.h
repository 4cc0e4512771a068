#pragma once
// The configuration tree: TOML values as marl holds them after parsing, each remembering where
// it was written (file and line, or the --set option), so every error can point at its source.

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <variant>
#include <vector>

namespace marl::config {

struct Origin {
  std::string source;  // a file path, or "--set" for a command-line override
  int line = 0;        // 1-based; 0 when unknown
  int column = 0;
  std::string describe() const;  // "path:line:column" or "--set key=value"
};

struct Value;
using Array = std::vector<Value>;
using Table = std::map<std::string, Value>;

struct Value {
  std::variant<bool, std::int64_t, double, std::string, Array, Table> data;
  Origin origin;

  bool is_bool() const { return std::holds_alternative<bool>(data); }
  bool is_int() const { return std::holds_alternative<std::int64_t>(data); }
  bool is_real() const { return std::holds_alternative<double>(data); }
  bool is_number() const { return is_int() || is_real(); }
  bool is_string() const { return std::holds_alternative<std::string>(data); }
  bool is_array() const { return std::holds_alternative<Array>(data); }
  bool is_table() const { return std::holds_alternative<Table>(data); }

  bool as_bool() const { return std::get<bool>(data); }
  std::int64_t as_int() const { return std::get<std::int64_t>(data); }
  double as_real() const { return is_int() ? static_cast<double>(as_int()) : std::get<double>(data); }
  const std::string& as_string() const { return std::get<std::string>(data); }
  const Array& as_array() const { return std::get<Array>(data); }
  Array& as_array() { return std::get<Array>(data); }
  const Table& as_table() const { return std::get<Table>(data); }
  Table& as_table() { return std::get<Table>(data); }

  // A short description of the value's type for error messages ("a string", "an array", ...).
  std::string type_name() const;
  // The value written as TOML (inline form), for error messages and `marl list`.
  std::string to_toml() const;
};

// Parses a TOML document; errors name the file and line.
Table parse_toml_text(const std::string& text, const std::string& source_name);
Table parse_toml_file(const std::string& path);

// Writes a table as a TOML document (used for the resolved config.toml of each run).
std::string format_toml_document(const Table& table);

// Deep merge: tables merge key by key, any other value in `overlay` replaces the one in `base`.
void merge_into(Table& base, const Table& overlay);

}  // namespace marl::config
