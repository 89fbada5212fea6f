// The one PYBIND11_MODULE of ubot._core; each area registers itself from bind_<area>.cpp.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_gp(py::module_& m);
void bind_model(py::module_& m);
void bind_solver(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "ubot C++ core: exact GP evaluation and global heading solves at control rate";
  m.attr("__version__") = "0.1.0";
  bind_gp(m);
  bind_model(m);
  bind_solver(m);
}
