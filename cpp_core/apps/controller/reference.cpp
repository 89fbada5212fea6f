// ubot-controller: see reference.hpp.
#include "reference.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "args.hpp"
#include "protocol_defs.h"

namespace ctl {

namespace {

std::string show(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

std::string trimmed(std::string s) {
  s.erase(std::remove_if(s.begin(), s.end(), [](char ch) { return ch == '\r' || ch == ' '; }), s.end());
  return s;
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream ss(line);
  std::string c;
  while (std::getline(ss, c, ',')) cells.push_back(trimmed(c));
  if (!line.empty() && line.back() == ',') cells.emplace_back();
  return cells;
}

}  // namespace

Reference read_reference(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open reference");
  std::string line;
  if (!std::getline(in, line)) throw std::runtime_error(path + ": row 1: empty file, expected t,vx_des,vy_des[,f]");
  if (line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);
  const std::vector<std::string> head = split(line);
  auto col = [&](const char* name) -> int {
    auto it = std::find(head.begin(), head.end(), name);
    return it == head.end() ? -1 : static_cast<int>(it - head.begin());
  };
  const int ct = col("t"), cx = col("vx_des"), cy = col("vy_des"), cf = col("f");
  if (ct < 0 || cx < 0 || cy < 0) throw std::runtime_error(path + ": row 1: missing column(s): need t,vx_des,vy_des");
  const double f_max_hz = UBOT_F_MAX_ABS_MHZ / double(UBOT_MHZ_PER_HZ);
  Reference r;
  r.has_f = cf >= 0;
  int row = 1;
  while (std::getline(in, line)) {
    ++row;
    if (trimmed(line).empty()) continue;
    const std::vector<std::string> cells = split(line);
    const std::string at = path + ": row " + std::to_string(row) + ": ";
    if (cells.size() != head.size()) {
      throw std::runtime_error(at + "has " + std::to_string(cells.size()) + " fields, header has " +
                               std::to_string(head.size()));
    }
    auto num = [&](int i, const char* name) {
      const std::string& s = cells[static_cast<size_t>(i)];
      double v = 0;
      if (!parse_decimal(s, &v)) {
        throw std::runtime_error(at + "column '" + name + "' is not a finite number ('" + s + "')");
      }
      return v;
    };
    const double t = num(ct, "t");
    for (const auto& c : {std::make_pair(cx, "vx_des"), std::make_pair(cy, "vy_des")}) {
      const double v = num(c.first, c.second);
      if (std::fabs(v) > kMaxSpeedUmS) {
        throw std::runtime_error(at + "column '" + c.second + "' = " + show(v) + " um/s is beyond " +
                                 show(kMaxSpeedUmS) + " um/s (a unit error?)");
      }
    }
    if (!r.t.empty()) {
      if (!(t > r.t.back())) throw std::runtime_error(at + "time does not increase");
      if (t - r.t.back() > kMaxStepS) {
        throw std::runtime_error(at + "time step of " + show(t - r.t.back()) + " s is longer than " +
                                 show(kMaxStepS) + " s");
      }
    }
    r.t.push_back(t);
    r.vx.push_back(num(cx, "vx_des"));
    r.vy.push_back(num(cy, "vy_des"));
    r.row.push_back(row);
    if (r.has_f) {
      const double f = num(cf, "f");
      if (!(f > 0) || f > f_max_hz) {
        throw std::runtime_error(at + "column 'f' = " + show(f) + " Hz must be in (0, " + show(f_max_hz) + "] Hz");
      }
      r.f.push_back(f);
    }
  }
  if (r.t.empty()) throw std::runtime_error(path + ": no data rows");
  return r;
}

}  // namespace ctl
