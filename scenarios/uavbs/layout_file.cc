#include "scenarios/uavbs/layout_file.h"

#include <cmath>
#include <exception>
#include <fmt/format.h>
#include <fstream>
#include <sstream>

#include "framework/core/error.h"

namespace marl::uavbs {

namespace {

std::string trim(std::string text) {
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return "";
  const auto last = text.find_last_not_of(" \t\r\n");
  return text.substr(first, last - first + 1);
}

}  // namespace

std::vector<Vec3> read_layout_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(fmt::format("{}: cannot open the layout file", path));
  std::string line;
  int number = 0;
  bool header = false;
  std::vector<Vec3> users;
  while (std::getline(in, line)) {
    ++number;
    const std::string text = trim(line);
    if (text.empty() || text[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream stream(text);
    std::string cell;
    while (std::getline(stream, cell, ',')) cells.push_back(trim(cell));
    if (!text.empty() && text.back() == ',') cells.push_back("");
    if (!header) {
      if (cells != std::vector<std::string>{"x", "y", "z"})
        throw Error(fmt::format("{}:{}: the header must be \"x,y,z\", got \"{}\"", path, number, text));
      header = true;
      continue;
    }
    if (cells.size() != 3)
      throw Error(fmt::format("{}:{}: expected 3 values x,y,z, got {}", path, number, cells.size()));
    Vec3 user;
    for (int axis = 0; axis < 3; ++axis) {
      std::size_t used = 0;
      double value = 0.0;
      try {
        value = std::stod(cells[axis], &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != cells[axis].size() || !std::isfinite(value))
        throw Error(fmt::format("{}:{}: \"{}\" is not a number", path, number, cells[axis]));
      user[axis] = value;
    }
    users.push_back(user);
  }
  if (!header) throw Error(fmt::format("{}: empty layout file (expected the header \"x,y,z\")", path));
  if (users.empty()) throw Error(fmt::format("{}: no users after the header", path));
  return users;
}

}  // namespace marl::uavbs
