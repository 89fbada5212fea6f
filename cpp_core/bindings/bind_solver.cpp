#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include <chrono>
#include <limits>

#include "ubot/heading_solver.hpp"

namespace py = pybind11;

namespace {
// Solve a batch; NaN rows come back with status != 0 and NaN heading.
template <class Solver>
py::tuple solve_batch(const Solver& s, const Eigen::MatrixXd& vd) {
  if (vd.cols() != 2) throw std::invalid_argument("solve: v_des must be (N, 2) µm/s");
  const Eigen::Index n = vd.rows();
  Eigen::VectorXd alpha(n), f(n), cost(n);
  Eigen::VectorXi status(n);
  Eigen::MatrixXd v(n, 2);
  {
    py::gil_scoped_release release;
    for (Eigen::Index i = 0; i < n; ++i) {
      const ubot::SolveResult r = s.solve(vd(i, 0), vd(i, 1));
      status(i) = static_cast<int>(r.status);
      const bool ok = r.status == ubot::SolveStatus::kOk;
      const double nan = std::numeric_limits<double>::quiet_NaN();
      alpha(i) = ok ? r.alpha_rad : nan;
      f(i) = ok ? r.f_hz : nan;
      cost(i) = ok ? r.cost : nan;
      v.row(i) = ok ? r.v_pred.transpose() : Eigen::RowVector2d(nan, nan);
    }
  }
  return py::make_tuple(alpha, f, cost, v, status);
}

template <class Solver>
Eigen::VectorXd time_solves(const Solver& s, const Eigen::MatrixXd& vd) {
  // Per-solve wall time (s) of each row, measured around the C++ call alone.
  Eigen::VectorXd t(vd.rows());
  py::gil_scoped_release release;
  volatile double sink = 0.0;
  for (Eigen::Index i = 0; i < vd.rows(); ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    sink = sink + s.solve(vd(i, 0), vd(i, 1)).alpha_rad;
    t(i) = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return t;
}
}  // namespace

void bind_solver(py::module_& m) {
  py::class_<ubot::HeadingSolver> hs(m, "HeadingSolver",
                                     "Global minimum of eq. 14 over alpha at a fixed f (exact or fast path).");
  py::enum_<ubot::HeadingSolver::Path>(hs, "Path").value("exact", ubot::HeadingSolver::Path::kExact).value("fast", ubot::HeadingSolver::Path::kFast);
  hs.def(py::init<const ubot::MismatchModel&, double, double, ubot::HeadingSolver::Path, int>(), py::arg("model"),
         py::arg("f_hz"), py::arg("kappa") = 0.0, py::arg("path") = ubot::HeadingSolver::Path::kExact, py::arg("grid") = 0,
         py::keep_alive<1, 2>(), py::call_guard<py::gil_scoped_release>())
      .def("solve", &solve_batch<ubot::HeadingSolver>, py::arg("v_des"),
           "Solve each row of v_des (N, 2) µm/s: returns (alpha rad, f Hz, cost, v_pred (N, 2), status).")
      .def("cost", &ubot::HeadingSolver::cost, py::arg("alpha"), py::arg("vdx"), py::arg("vdy"))
      .def("time_solves", &time_solves<ubot::HeadingSolver>, py::arg("v_des"), "Per-solve seconds, one per row.")
      .def_property_readonly("fast_mean_error", &ubot::HeadingSolver::fast_mean_error,
                             "max |Fourier series − exact| of the velocity, µm/s, measured at build")
      .def_property_readonly("fast_var_error", &ubot::HeadingSolver::fast_var_error)
      .def_property_readonly("fourier_terms", &ubot::HeadingSolver::fourier_terms)
      .def_property_readonly("grid_size", &ubot::HeadingSolver::grid_size)
      .def_property_readonly("exact_terms", &ubot::HeadingSolver::exact_terms,
                             "support points of the exact x-axis sum after merging duplicate inputs")
      .def_property_readonly("f_hz", &ubot::HeadingSolver::f_hz);

  py::class_<ubot::FreeFrequencySolver>(m, "FreeFrequencySolver",
                                         "Global minimum of eq. 14 over (alpha, f) for a model with f as input.")
      .def(py::init<const ubot::MismatchModel&, double, double, double, int, int>(), py::arg("model"),
           py::arg("f_min_hz"), py::arg("f_max_hz"), py::arg("kappa") = 0.0, py::arg("grid_alpha") = 0,
           py::arg("grid_f") = 0, py::keep_alive<1, 2>(), py::call_guard<py::gil_scoped_release>())
      .def("solve", &solve_batch<ubot::FreeFrequencySolver>, py::arg("v_des"))
      .def("cost", &ubot::FreeFrequencySolver::cost, py::arg("alpha"), py::arg("f"), py::arg("vdx"), py::arg("vdy"))
      .def("time_solves", &time_solves<ubot::FreeFrequencySolver>, py::arg("v_des"))
      .def_property_readonly("kappa", &ubot::FreeFrequencySolver::kappa);
}
