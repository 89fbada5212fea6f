// The one PYBIND11_MODULE of ubot._core; each area registers itself from bind_<area>.cpp.
#include <pybind11/pybind11.h>

#ifndef UBOT_VERSION
#error "UBOT_VERSION must be defined by CMake (the project version, from pyproject.toml)"
#endif

namespace py = pybind11;

void bind_io(py::module_& m);
void bind_learn(py::module_& m);
void bind_model(py::module_& m);
void bind_mpc(py::module_& m);
void bind_multibot(py::module_& m);
void bind_solver(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "ubot C++ core: exact GP evaluation and global heading solves at control rate";
  m.attr("__version__") = UBOT_VERSION;
#ifdef UBOT_GIT_COMMIT
  m.attr("__git_commit__") = UBOT_GIT_COMMIT;
#else
  m.attr("__git_commit__") = "unknown";
#endif
  bind_io(m);
  bind_learn(m);
  bind_model(m);
  bind_mpc(m);
  bind_multibot(m);
  bind_solver(m);
}
