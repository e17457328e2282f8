#include "vitrine/mapping/correspondence.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <sstream>

#include "vitrine/core/error.h"

namespace vitrine::mapping {
namespace {

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) cells.push_back(Trim(cell));
  if (!line.empty() && line.back() == ',') cells.push_back("");
  return cells;
}

bool ParseDouble(const std::string& s, double& value) {
  if (s.empty()) return false;
  const char* begin = s.data();
  if (*begin == '+') ++begin;
  const auto [ptr, ec] = std::from_chars(begin, s.data() + s.size(), value);
  return ec == std::errc() && ptr == s.data() + s.size() && std::isfinite(value);
}

// Smallest / largest eigenvalue of the 2x2 covariance: ~0 for collinear points.
double SpreadRatio(const std::vector<Eigen::Vector2d>& p) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& x : p) mean += x;
  mean /= static_cast<double>(p.size());
  Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
  for (const auto& x : p) c += (x - mean) * (x - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(c);
  const double hi = es.eigenvalues()(1);
  return hi <= 0 ? 0.0 : std::max(0.0, es.eigenvalues()(0)) / hi;
}

}  // namespace

Correspondences ParseCorrespondencesCsv(const std::string& text, const std::string& name) {
  std::istringstream in(text);
  std::string line;
  int number = 0;
  std::array<int, 4> column{-1, -1, -1, -1};  // u, v, X, Y
  std::size_t header_cells = 0;
  bool have_header = false;
  Correspondences data;
  while (std::getline(in, line)) {
    ++number;
    const std::string t = Trim(line);
    if (t.empty() || t[0] == '#') continue;
    const auto cells = SplitCsv(t);
    if (!have_header) {
      static const std::array<const char*, 4> kNames{"u", "v", "X", "Y"};
      for (std::size_t i = 0; i < cells.size(); ++i) {
        for (int k = 0; k < 4; ++k) {
          if (cells[i] == kNames[k] || (k >= 2 && cells[i].size() == 1 && std::toupper(cells[i][0]) == kNames[k][0])) {
            if (column[k] >= 0) throw InputError(name, fmt::format("line {}: column '{}' appears twice in the header", number, kNames[k]));
            column[k] = static_cast<int>(i);
          }
        }
      }
      for (int k = 0; k < 4; ++k) {
        if (column[k] < 0) {
          throw InputError(name, fmt::format("line {}: header must name the columns u,v,X,Y (found '{}')", number, t));
        }
      }
      header_cells = cells.size();
      have_header = true;
      continue;
    }
    if (cells.size() != header_cells) {
      throw InputError(name, fmt::format("line {}: expected {} comma-separated values, found {}", number, header_cells, cells.size()));
    }
    std::array<double, 4> v{};
    for (int k = 0; k < 4; ++k) {
      if (!ParseDouble(cells[column[k]], v[k])) {
        throw InputError(name, fmt::format("line {}: column {} is not a finite number: '{}'", number, column[k] + 1, cells[column[k]]));
      }
    }
    data.push_back({Eigen::Vector2d(v[0], v[1]), Eigen::Vector2d(v[2], v[3])});
  }
  if (!have_header) throw InputError(name, "empty file: expected a header u,v,X,Y and data rows");
  if (data.empty()) throw InputError(name, "no correspondences after the header");
  return data;
}

Correspondences ReadCorrespondencesCsv(const fs::path& path) { return ParseCorrespondencesCsv(ReadFile(path), path.string()); }

void WriteCorrespondencesCsv(const fs::path& path, const Correspondences& data) {
  std::string out = "u,v,X,Y\n";
  for (const auto& c : data) {
    out += fmt::format("{},{},{},{}\n", c.image.x(), c.image.y(), c.floor.x(), c.floor.y());
  }
  WriteFileAtomically(path, out);
}

void RequireNonDegenerate(const Correspondences& data, std::size_t min_points, const std::string& what) {
  if (data.size() < min_points) {
    throw InputError(what, fmt::format("{} correspondences, at least {} are needed", data.size(), min_points));
  }
  std::vector<Eigen::Vector2d> img, flr;
  for (const auto& c : data) {
    img.push_back(c.image);
    flr.push_back(c.floor);
  }
  constexpr double kMinRatio = 1e-8;
  if (SpreadRatio(img) < kMinRatio) throw InputError(what, "degenerate correspondences: the image points are collinear");
  if (SpreadRatio(flr) < kMinRatio) throw InputError(what, "degenerate correspondences: the floor points are collinear");
}

}  // namespace vitrine::mapping
