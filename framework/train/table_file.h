#pragma once
// A CSV table kept in memory and written atomically: rows of named columns, where a column that
// appears later (an update statistic after the warm-up) is added and left empty in older rows.
// Numbers are written in their shortest exact form, so a table read back is the same table.

#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace marl {

class TableFile {
 public:
  using Row = std::map<std::string, std::string>;

  // Columns that always come first, in this order; the others follow in first-seen order.
  explicit TableFile(std::vector<std::string> leading_columns = {}) : columns_(std::move(leading_columns)) {}

  void add_row(const std::map<std::string, double>& numbers, const Row& text = {});
  std::size_t size() const { return rows_.size(); }
  const std::vector<std::string>& columns() const { return columns_; }
  const std::vector<Row>& rows() const { return rows_; }

  std::string to_csv() const;
  void write(const std::filesystem::path& path) const;  // atomically
  // Reads a table written by write(), keeping its first `keep_rows` rows; throws when the file
  // has fewer.
  static TableFile read(const std::filesystem::path& path, std::size_t keep_rows);
  // Reads every row.
  static TableFile read_all(const std::filesystem::path& path);

  static std::string format_number(double value);  // "" for NaN (a missing value)

 private:
  std::vector<std::string> columns_;
  std::vector<Row> rows_;
};

}  // namespace marl
