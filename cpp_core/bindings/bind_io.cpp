// Fast exact CSV text for ubot.io.table: shortest round-trip decimal of each double
// (std::to_chars, the same digits as Python's repr), ~20x faster than repr per value.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include <charconv>
#include <string>

namespace py = pybind11;

namespace {
using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

std::string format_csv_rows(const Eigen::Ref<const RowMajor>& m) {
  std::string out;
  out.reserve(static_cast<size_t>(m.size()) * 20 + static_cast<size_t>(m.rows()));
  char buf[32];
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    for (Eigen::Index j = 0; j < m.cols(); ++j) {
      if (j) out.push_back(',');
      const double v = m(i, j);
      auto res = std::to_chars(buf, buf + sizeof buf, v);
      out.append(buf, res.ptr);
      // Python writes integral floats as "2.0"; keep the CSV readable the same way.
      bool plain_int = true;
      for (char* p = buf; p < res.ptr; ++p) {
        if (*p == '.' || *p == 'e' || *p == 'n' || *p == 'i') plain_int = false;
      }
      if (plain_int) out.append(".0");
    }
    out.push_back('\n');
  }
  return out;
}
}  // namespace

void bind_io(py::module_& m) {
  m.def(
      "format_csv_rows",
      [](const Eigen::Ref<const RowMajor>& rows) {
        std::string s;
        {
          py::gil_scoped_release release;
          s = format_csv_rows(rows);
        }
        return py::str(s);
      },
      py::arg("rows"), "CSV lines (comma separated, one per row, each ending in a newline) of a float matrix, "
                       "each number as its shortest round-trip decimal.");
}
