// ubot._core.MultiBotPlanner: the multi-bot minimum-time planner of multibot.hpp.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "ubot/multibot.hpp"

namespace py = pybind11;

void bind_multibot(py::module_& m) {
  m.def(
      "solve_min_sum_lp",
      [](const Eigen::MatrixXd& A, const Eigen::VectorXd& b, double tol) {
        const ubot::LpResult r = ubot::solve_min_sum_lp(A, b, tol);
        return py::make_tuple(Eigen::VectorXd(r.x), r.feasible, r.objective, r.infeasibility, r.pivots);
      },
      py::arg("A"), py::arg("b"), py::arg("tol") = 1e-9,
      "min sum(x) s.t. A x = b, x >= 0: (x, feasible, objective, infeasibility, pivots); infeasible: the "
      "least sum|A x - b|.");

  py::class_<ubot::MultiBotSettings>(m, "MultiBotSettings", "Settings of MultiBotPlanner (docs/multibot.md).")
      .def(py::init<>())
      .def_readwrite("dt_s", &ubot::MultiBotSettings::dt_s)
      .def_readwrite("f_candidates_hz", &ubot::MultiBotSettings::f_candidates_hz)
      .def_readwrite("headings", &ubot::MultiBotSettings::headings)
      .def_readwrite("allow_off", &ubot::MultiBotSettings::allow_off)
      .def_readwrite("hold_frames", &ubot::MultiBotSettings::hold_frames)
      .def_readwrite("n_sigma", &ubot::MultiBotSettings::n_sigma)
      .def_readwrite("separable_tol_um_s", &ubot::MultiBotSettings::separable_tol_um_s)
      .def("validate", &ubot::MultiBotSettings::validate);

  py::class_<ubot::MultiBotPlanner>(m, "MultiBotPlanner",
                                    "Minimum-time plan of (alpha, f) for several bots under one field (C++ core).")
      .def(py::init<std::vector<ubot::MismatchModel>, const ubot::MultiBotSettings&>(), py::arg("models"),
           py::arg("settings"))
      .def_property_readonly("n_bots", &ubot::MultiBotPlanner::n_bots)
      .def_property_readonly("alpha_grid", [](const ubot::MultiBotPlanner& p) { return Eigen::VectorXd(p.alpha_grid()); })
      .def_property_readonly("f_grid", [](const ubot::MultiBotPlanner& p) { return Eigen::VectorXd(p.f_grid()); })
      .def_property_readonly("velocities", [](const ubot::MultiBotPlanner& p) { return Eigen::MatrixXd(p.velocities()); })
      .def_property_readonly("stds", [](const ubot::MultiBotPlanner& p) { return Eigen::MatrixXd(p.stds()); })
      .def(
          "plan",
          [](const ubot::MultiBotPlanner& p, const Eigen::MatrixX2d& pos, const Eigen::MatrixX2d& goals) {
            const ubot::LpResult r = p.plan(pos, goals);
            return py::make_tuple(Eigen::VectorXd(r.x), r.feasible, r.objective, r.infeasibility);
          },
          py::arg("positions_um"), py::arg("goals_um"), "(durations_s per grid command, feasible, sum, residual_um)")
      .def(
          "step",
          [](ubot::MultiBotPlanner& p, const Eigen::MatrixX2d& pos, const Eigen::MatrixX2d& goals) {
            ubot::MultiBotStep r;
            {
              py::gil_scoped_release release;
              r = p.step(pos, goals);
            }
            py::dict d;
            d["alpha_rad"] = r.alpha_rad;
            d["f_hz"] = r.f_hz;
            d["column"] = r.column;
            d["time_to_goal_s"] = r.time_to_goal_s;
            d["hold_s"] = r.hold_s;
            d["residual_um"] = r.residual_um;
            d["feasible"] = r.feasible;
            d["commands"] = r.commands;
            d["pivots"] = r.pivots;
            return d;
          },
          py::arg("positions_um"), py::arg("goals_um"), "One frame: the command to apply and the plan's summary.")
      .def("reset", &ubot::MultiBotPlanner::reset)
      .def(
          "separability",
          [](const ubot::MultiBotPlanner& p, int i, int j) {
            const ubot::Separability s = p.separability(i, j);
            py::dict d;
            d["ratio"] = s.ratio;
            d["offset_um_s"] = Eigen::Vector2d(s.offset_um_s);
            d["max_excess_um_s"] = s.max_excess_um_s;
            d["residual_um_s"] = s.residual_um_s;
            d["std_um_s"] = s.std_um_s;
            d["alpha_rad"] = s.alpha_rad;
            d["f_hz"] = s.f_hz;
            d["separable"] = s.separable;
            return d;
          },
          py::arg("i"), py::arg("j"), "Whether the models show bots i and j can be separated, and why.");
}
