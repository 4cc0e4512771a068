#include "framework/config/value.h"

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
      entries.emplace(std::string(key.str()), std::move(child));
    }
    value.data = std::move(entries);
  } else {
    throw Error(value.origin.describe() + ": dates and times are not supported in marl configs");
  }
  return value;
}

void to_toml_node(const Value& value, toml::array& parent);
void to_toml_node(const Value& value, toml::table& parent, const std::string& key);

toml::table to_toml_table(const Table& table) {
  toml::table result;
  for (const auto& [key, value] : table) to_toml_node(value, result, key);
  return result;
}

toml::array to_toml_array(const Array& array) {
  toml::array result;
  for (const auto& element : array) to_toml_node(element, result);
  return result;
}

void to_toml_node(const Value& value, toml::array& parent) {
  if (value.is_bool()) parent.push_back(value.as_bool());
  else if (value.is_int()) parent.push_back(value.as_int());
  else if (value.is_real()) parent.push_back(std::get<double>(value.data));
  else if (value.is_string()) parent.push_back(value.as_string());
  else if (value.is_array()) parent.push_back(to_toml_array(value.as_array()));
  else parent.push_back(to_toml_table(value.as_table()));
}

void to_toml_node(const Value& value, toml::table& parent, const std::string& key) {
  if (value.is_bool()) parent.insert(key, value.as_bool());
  else if (value.is_int()) parent.insert(key, value.as_int());
  else if (value.is_real()) parent.insert(key, std::get<double>(value.data));
  else if (value.is_string()) parent.insert(key, value.as_string());
  else if (value.is_array()) parent.insert(key, to_toml_array(value.as_array()));
  else parent.insert(key, to_toml_table(value.as_table()));
}

}  // namespace

std::string Value::to_toml() const {
  toml::array wrapper;
  to_toml_node(*this, wrapper);
  std::ostringstream out;
  out << toml::toml_formatter(*wrapper.get(0), toml::format_flags::none);
  return out.str();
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
  std::ostringstream out;
  out << toml::toml_formatter(to_toml_table(table), toml::format_flags::none) << "\n";
  return out.str();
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
