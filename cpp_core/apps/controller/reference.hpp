// ubot-controller: the reference trajectory (CSV: t s, vx_des, vy_des um/s[, f Hz]).
#pragma once

#include <string>
#include <vector>

namespace ctl {

// Limits a reference row must keep (else: one line naming the file, the row and the value).
constexpr double kMaxStepS = 3600.0;      // between two rows: longer is a unit error, and never ends
constexpr double kMaxSpeedUmS = 10000.0;  // 1 cm/s: far beyond any rolling microrobot, so a unit error

struct Reference {
  std::vector<double> t, vx, vy, f;
  std::vector<int> row;  // CSV row of each entry (header = row 1)
  bool has_f = false;
};

// Reads and checks the whole file (a UTF-8 byte-order mark is accepted).
Reference read_reference(const std::string& path);

}  // namespace ctl
