#include "framework/train/table_file.h"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <sstream>

#include "framework/core/error.h"
#include "framework/core/io.h"

namespace marl {

std::string TableFile::format_number(double value) {
  if (std::isnan(value)) return "";
  return fmt::format("{}", value);
}

void TableFile::add_row(const std::map<std::string, double>& numbers, const Row& text) {
  Row row = text;
  for (const auto& [key, value] : numbers) row[key] = format_number(value);
  for (const auto& [key, value] : row)
    if (std::find(columns_.begin(), columns_.end(), key) == columns_.end()) columns_.push_back(key);
  rows_.push_back(std::move(row));
}

std::string TableFile::to_csv() const {
  std::string out;
  for (std::size_t i = 0; i < columns_.size(); ++i) out += (i ? "," : "") + columns_[i];
  out += "\n";
  for (const auto& row : rows_) {
    for (std::size_t i = 0; i < columns_.size(); ++i) {
      if (i) out += ",";
      if (auto found = row.find(columns_[i]); found != row.end()) out += found->second;
    }
    out += "\n";
  }
  return out;
}

void TableFile::write(const std::filesystem::path& path) const { write_file_atomically(path, to_csv()); }

TableFile TableFile::read(const std::filesystem::path& path, std::size_t keep_rows) {
  std::istringstream in(read_text_file(path));
  std::string line;
  TableFile table;
  auto split = [](const std::string& text) {
    std::vector<std::string> fields;
    std::size_t start = 0;
    while (true) {
      const auto comma = text.find(',', start);
      fields.push_back(text.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    return fields;
  };
  if (!std::getline(in, line)) {
    if (keep_rows == 0) return table;
    throw Error(path.string() + ": empty, expected " + std::to_string(keep_rows) + " rows");
  }
  table.columns_ = split(line);
  while (table.rows_.size() < keep_rows && std::getline(in, line)) {
    const auto fields = split(line);
    if (fields.size() != table.columns_.size())
      throw Error(path.string() + ":" + std::to_string(table.rows_.size() + 2) + ": expected " +
                  std::to_string(table.columns_.size()) + " fields, found " + std::to_string(fields.size()));
    Row row;
    for (std::size_t i = 0; i < fields.size(); ++i)
      if (!fields[i].empty()) row[table.columns_[i]] = fields[i];
    table.rows_.push_back(std::move(row));
  }
  if (table.rows_.size() < keep_rows)
    throw Error(path.string() + ": has " + std::to_string(table.rows_.size()) + " rows, the checkpoint expects " +
                std::to_string(keep_rows));
  return table;
}

TableFile TableFile::read_all(const std::filesystem::path& path) {
  std::size_t lines = 0;
  for (char c : read_text_file(path)) lines += c == '\n';
  return read(path, lines > 0 ? lines - 1 : 0);
}

}  // namespace marl
