#include "framework/config/value.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <toml++/toml.h>

#include "framework/core/error.h"

namespace marl::config {

std::string Origin::describe() const {
  if (line <= 0) return source;
  return source + ":" + std::to_string(line) + ":" + std::to_string(column);
}

std::string Value::type_name() const {
  if (is_bool()) return "a boolean";
  if (is_int()) return "an integer";
  if (is_real()) return "a real number";
  if (is_string()) return "a string";
  if (is_array()) return "an array";
  return "a table";
}

namespace {

Value from_toml(const toml::node& node, const std::string& source) {
  Value value;
  const auto& begin = node.source().begin;
  value.origin = {source, static_cast<int>(begin.line), static_cast<int>(begin.column)};
  if (auto* b = node.as_boolean()) {
    value.data = b->get();
  } else if (auto* i = node.as_integer()) {
    value.data = static_cast<std::int64_t>(i->get());
  } else if (auto* f = node.as_floating_point()) {
    value.data = f->get();
  } else if (auto* s = node.as_string()) {
    // A NUL would cut the text wherever it reaches a C string (a file name opens a shorter path).
    if (s->get().find('\0') != std::string::npos)
      throw Error(value.origin.describe() + ": a string may not contain a NUL character (\\u0000)");
    value.data = std::string(s->get());
  } else if (auto* a = node.as_array()) {
    Array items;
    for (const auto& element : *a) items.push_back(from_toml(element, source));
    value.data = std::move(items);
  } else if (auto* t = node.as_table()) {
    Table entries;
    for (const auto& [key, element] : *t) {
      Value child = from_toml(element, source);
      // Errors point at the key, where the user looks for it.
      const auto& key_begin = key.source().begin;
      if (key_begin.line > 0) child.origin = {source, static_cast<int>(key_begin.line), static_cast<int>(key_begin.column)};
      if (key.str().find('\0') != std::string_view::npos) {
        std::string shown(key.str());
        for (std::size_t at = shown.find('\0'); at != std::string::npos; at = shown.find('\0', at)) shown.replace(at, 1, "\\u0000");
        throw Error(child.origin.describe() + ": key \"" + shown + "\" contains a NUL character (not allowed in keys)");
      }
      entries.emplace(std::string(key.str()), std::move(child));
    }
    value.data = std::move(entries);
  } else {
    throw Error(value.origin.describe() + ": dates and times are not supported in marl configs");
  }
  return value;
}

// The writer is marl's own rather than toml++'s formatter, which prints every real with 17
// significant digits (0.1 as 0.10000000000000001): reals here are written in their shortest
// form that reads back exactly (std::to_chars), so `marl list` and config.toml show what the
// user would have typed.
std::string real_text(double number) {
  if (std::isnan(number)) return "nan";
  if (std::isinf(number)) return number > 0 ? "inf" : "-inf";
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, number);
  std::string text(buffer, result.ptr);
  // 5e-04 as 5e-4: no leading zeros in the exponent.
  if (const auto e = text.find('e'); e != std::string::npos) {
    std::size_t digits = e + 1 + (text[e + 1] == '-' || text[e + 1] == '+');
    while (digits + 1 < text.size() && text[digits] == '0') text.erase(digits, 1);
  }
  // TOML needs a fraction or an exponent to read a float back as one.
  if (text.find_first_of(".e") == std::string::npos) text += ".0";
  return text;
}

std::string quoted(const std::string& text) {
  std::string out = "\"";
  for (const char c : text) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\b': out += "\\b"; break;
      case '\t': out += "\\t"; break;
      case '\n': out += "\\n"; break;
      case '\f': out += "\\f"; break;
      case '\r': out += "\\r"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
          char escape[8];
          std::snprintf(escape, sizeof escape, "\\u%04x", static_cast<unsigned>(static_cast<unsigned char>(c)));
          out += escape;
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

std::string key_text(const std::string& key) {
  const bool bare = !key.empty() && std::all_of(key.begin(), key.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
  });
  return bare ? key : quoted(key);
}

// The inline form: scalars, [a, b] arrays and { k = v } tables.
void write_inline(const Value& value, std::string& out) {
  if (value.is_bool()) {
    out += value.as_bool() ? "true" : "false";
  } else if (value.is_int()) {
    out += std::to_string(value.as_int());
  } else if (value.is_real()) {
    out += real_text(std::get<double>(value.data));
  } else if (value.is_string()) {
    out += quoted(value.as_string());
  } else if (value.is_array()) {
    out += '[';
    bool first = true;
    for (const auto& element : value.as_array()) {
      out += first ? "" : ", ";
      first = false;
      write_inline(element, out);
    }
    out += ']';
  } else {
    const auto& table = value.as_table();
    if (table.empty()) {
      out += "{}";
      return;
    }
    out += "{ ";
    bool first = true;
    for (const auto& [key, element] : table) {
      out += first ? "" : ", ";
      first = false;
      out += key_text(key) + " = ";
      write_inline(element, out);
    }
    out += " }";
  }
}

// A table as a document section: its non-table entries as `key = value` lines, then each
// sub-table under its own [dotted.header].
void write_section(const Table& table, const std::string& header, std::string& out) {
  for (const auto& [key, value] : table) {
    if (value.is_table()) continue;
    out += key_text(key) + " = ";
    write_inline(value, out);
    out += '\n';
  }
  for (const auto& [key, value] : table) {
    if (!value.is_table()) continue;
    const std::string child = header.empty() ? key_text(key) : header + "." + key_text(key);
    if (!out.empty()) out += '\n';
    out += "[" + child + "]\n";
    write_section(value.as_table(), child, out);
  }
}

}  // namespace

std::string Value::to_toml() const {
  std::string out;
  write_inline(*this, out);
  return out;
}

Table parse_toml_text(const std::string& text, const std::string& source_name) {
  try {
    toml::table table = toml::parse(text, source_name);
    return from_toml(table, source_name).as_table();
  } catch (const toml::parse_error& error) {
    const auto& begin = error.source().begin;
    throw Error(source_name + ":" + std::to_string(begin.line) + ":" + std::to_string(begin.column) +
                ": malformed TOML: " + std::string(error.description()));
  }
}

Table parse_toml_file(const std::string& path) {
  std::string text;
  {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw Error(path + ": cannot open config file (does it exist?)");
    std::ostringstream buffer;
    buffer << in.rdbuf();
    text = buffer.str();
  }
  return parse_toml_text(text, path);
}

std::string format_toml_document(const Table& table) {
  std::string out;
  write_section(table, "", out);
  return out;
}

void merge_into(Table& base, const Table& overlay) {
  for (const auto& [key, value] : overlay) {
    auto found = base.find(key);
    if (found != base.end() && found->second.is_table() && value.is_table()) {
      merge_into(found->second.as_table(), value.as_table());
      found->second.origin = value.origin;
    } else {
      base[key] = value;
    }
  }
}

}  // namespace marl::config
