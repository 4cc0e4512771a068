#include "framework/config/loader.h"

#include <algorithm>
#include <filesystem>
#include <fmt/format.h>

#include "framework/core/error.h"

namespace marl::config {
namespace {

Table load_recursive(const std::filesystem::path& path, std::vector<std::filesystem::path>& chain,
                     const std::string& included_from) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    if (included_from.empty()) throw Error(path.string() + ": config file not found");
    throw Error(included_from + ": extends \"" + path.string() + "\": file not found");
  }
  // A folder would read as an empty config and a device (/dev/zero) might never end.
  if (!std::filesystem::is_regular_file(path, ec)) {
    if (included_from.empty()) throw Error(path.string() + ": not a regular file (a config is a TOML file)");
    throw Error(included_from + ": extends \"" + path.string() + "\": not a regular file (expected a TOML file)");
  }
  const auto canonical = std::filesystem::weakly_canonical(path);
  if (std::find(chain.begin(), chain.end(), canonical) != chain.end()) {
    std::string cycle;
    for (const auto& link : chain) cycle += link.string() + " -> ";
    throw Error(included_from + ": extends forms a cycle: " + cycle + canonical.string());
  }
  chain.push_back(canonical);
  Table own = parse_toml_file(path.string());
  Table result;
  if (auto found = own.find("extends"); found != own.end()) {
    std::vector<const Value*> bases;
    const Value& extends = found->second;
    if (extends.is_string()) {
      bases.push_back(&extends);
    } else if (extends.is_array()) {
      for (const auto& item : extends.as_array()) {
        if (!item.is_string()) throw Error(item.origin.describe() + ": extends: expected file names (strings), got " + item.type_name());
        bases.push_back(&item);
      }
    } else {
      throw Error(extends.origin.describe() + ": extends: expected a file name or an array of file names, got " + extends.type_name());
    }
    for (const Value* base : bases) {
      std::filesystem::path base_path = base->as_string();
      if (base_path.is_relative()) base_path = path.parent_path() / base_path;
      merge_into(result, load_recursive(base_path, chain, base->origin.describe()));
    }
    own.erase(found);
  }
  merge_into(result, own);
  chain.pop_back();
  return result;
}

bool valid_key_part(const std::string& part) {
  return !part.empty() && std::all_of(part.begin(), part.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
  });
}

}  // namespace

Table load_config_file(const std::string& path) {
  std::vector<std::filesystem::path> chain;
  return load_recursive(path, chain, "");
}

Value parse_override_value(const std::string& text, const std::string& assignment) {
  const std::string source = "--set " + assignment;
  try {
    Table parsed = parse_toml_text("value = " + text, source);
    Value value = parsed.at("value");
    value.origin = {source, 0, 0};
    // Nested elements point at the option too.
    auto relabel = [&](auto&& self, Value& v) -> void {
      v.origin = {source, 0, 0};
      if (v.is_array()) for (auto& item : v.as_array()) self(self, item);
      if (v.is_table()) for (auto& [k, item] : v.as_table()) self(self, item);
    };
    relabel(relabel, value);
    return value;
  } catch (const Error&) {
    // A bare word (letters, digits, - _ . / :) is a string; anything else that is not valid
    // TOML is an error, so that a broken array or quote is not silently taken as text.
    const bool bare = !text.empty() && std::all_of(text.begin(), text.end(), [](char c) {
      return std::isalnum(static_cast<unsigned char>(c)) || std::string_view("-_./:+@").find(c) != std::string_view::npos;
    });
    if (!bare)
      throw Error(source + ": the value '" + text +
                  "' is neither a TOML value (number, true/false, \"string\", [array], {table}) nor a bare word");
    Value value;
    value.data = text;
    value.origin = {source, 0, 0};
    return value;
  }
}

void apply_override(Table& tree, const std::string& assignment) {
  const auto equals = assignment.find('=');
  if (equals == std::string::npos)
    throw Error("--set " + assignment + ": expected key=value (for example --set trainer.episodes=100)");
  std::string key = assignment.substr(0, equals);
  key.erase(key.find_last_not_of(' ') + 1);
  key.erase(0, key.find_first_not_of(' '));
  std::string text = assignment.substr(equals + 1);
  text.erase(0, text.find_first_not_of(' '));
  if (key.empty()) throw Error("--set " + assignment + ": the key before '=' is empty");
  std::vector<std::string> parts;
  for (std::size_t start = 0;;) {
    const auto dot = key.find('.', start);
    parts.push_back(key.substr(start, dot == std::string::npos ? std::string::npos : dot - start));
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  for (const auto& part : parts)
    if (!valid_key_part(part))
      throw Error("--set " + assignment + ": '" + key + "' is not a valid dotted key (letters, digits, _ and - separated by dots)");
  Value value = parse_override_value(text, assignment);
  Table* current = &tree;
  std::string walked;
  for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
    walked += (walked.empty() ? "" : ".") + parts[i];
    auto found = current->find(parts[i]);
    if (found == current->end()) {
      Value table;
      table.data = Table{};
      table.origin = {"--set " + assignment, 0, 0};
      found = current->emplace(parts[i], std::move(table)).first;
    } else if (!found->second.is_table()) {
      throw Error("--set " + assignment + ": '" + walked + "' is " + found->second.type_name() + " (set at " +
                  found->second.origin.describe() + "), not a table, so it has no key '" + parts[i + 1] + "'");
    }
    Value& child = found->second;
    current = &child.as_table();
  }
  (*current)[parts.back()] = value;
}

void apply_overrides(Table& tree, const std::vector<std::string>& assignments) {
  for (const auto& assignment : assignments) apply_override(tree, assignment);
}

}  // namespace marl::config
