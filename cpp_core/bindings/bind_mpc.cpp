// ubot._core.MpcPlanner: the receding-horizon planner of mpc.hpp.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "ubot/mpc.hpp"

namespace py = pybind11;

void bind_mpc(py::module_& m) {
  py::class_<ubot::MpcSettings>(m, "MpcSettings", "Settings of MpcPlanner (units in the names; docs/planner.md).")
      .def(py::init<>())
      .def_readwrite("horizon", &ubot::MpcSettings::horizon)
      .def_readwrite("dt_s", &ubot::MpcSettings::dt_s)
      .def_readwrite("f_min_hz", &ubot::MpcSettings::f_min_hz)
      .def_readwrite("f_max_hz", &ubot::MpcSettings::f_max_hz)
      .def_readwrite("df_max_hz", &ubot::MpcSettings::df_max_hz)
      .def_readwrite("dalpha_max_rad", &ubot::MpcSettings::dalpha_max_rad)
      .def_readwrite("dalpha_max_near_cell_rad", &ubot::MpcSettings::dalpha_max_near_cell_rad)
      .def_readwrite("df_max_near_cell_hz", &ubot::MpcSettings::df_max_near_cell_hz)
      .def_readwrite("f_model_hz", &ubot::MpcSettings::f_model_hz)
      .def_readwrite("w_pos", &ubot::MpcSettings::w_pos)
      .def_readwrite("w_terminal", &ubot::MpcSettings::w_terminal)
      .def_readwrite("w_df", &ubot::MpcSettings::w_df)
      .def_readwrite("w_dalpha", &ubot::MpcSettings::w_dalpha)
      .def_readwrite("kappa", &ubot::MpcSettings::kappa)
      .def_readwrite("w_obs", &ubot::MpcSettings::w_obs)
      .def_readwrite("bot_radius_um", &ubot::MpcSettings::bot_radius_um)
      .def_readwrite("n_sigma", &ubot::MpcSettings::n_sigma)
      .def_readwrite("position_sigma_um", &ubot::MpcSettings::position_sigma_um)
      .def_readwrite("diffusion_um2_s", &ubot::MpcSettings::diffusion_um2_s)
      .def_readwrite("iterations", &ubot::MpcSettings::iterations)
      .def_readwrite("velocity_sigma_um_s", &ubot::MpcSettings::velocity_sigma_um_s)
      .def_readwrite("delay_frames", &ubot::MpcSettings::delay_frames)
      .def_readwrite("detours", &ubot::MpcSettings::detours)
      .def_readwrite("global_candidate", &ubot::MpcSettings::global_candidate)
      .def_readwrite("barrier_rate", &ubot::MpcSettings::barrier_rate)
      .def_readwrite("barrier_n_sigma", &ubot::MpcSettings::barrier_n_sigma)
      .def_readwrite("table", &ubot::MpcSettings::table)
      .def_readwrite("table_alpha", &ubot::MpcSettings::table_alpha)
      .def_readwrite("table_f", &ubot::MpcSettings::table_f)
      .def("validate", &ubot::MpcSettings::validate);

  py::class_<ubot::MpcPlanner>(m, "MpcPlanner", "Receding-horizon planner on the learned model (C++ core).")
      .def(py::init<const ubot::MismatchModel&, const ubot::MpcSettings&>(), py::arg("model"), py::arg("settings"))
      .def_property_readonly("settings", &ubot::MpcPlanner::settings)
      .def(
          "set_obstacles",
          [](ubot::MpcPlanner& p, const Eigen::MatrixXd& xyr) {
            if (xyr.size() && xyr.cols() != 3) throw std::invalid_argument("set_obstacles: need rows x_um, y_um, radius_um");
            std::vector<ubot::MpcObstacle> obs;
            for (Eigen::Index i = 0; i < xyr.rows(); ++i) {
              if (!xyr.row(i).allFinite() || xyr(i, 2) < 0)
                throw std::invalid_argument("set_obstacles: row " + std::to_string(i) + " is not finite or has radius < 0");
              obs.push_back({xyr(i, 0), xyr(i, 1), xyr(i, 2)});
            }
            p.set_obstacles(std::move(obs));
          },
          py::arg("xyr_um"), "Circles (N, 3): x_um, y_um, radius_um.")
      .def("reset", &ubot::MpcPlanner::reset, py::arg("alpha_rad"), py::arg("f_hz"))
      .def(
          "step",
          [](ubot::MpcPlanner& p, const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref, const Eigen::MatrixX2d& bias) {
            ubot::MpcResult r;
            {
              py::gil_scoped_release release;
              r = p.step(p0, ref, bias);
            }
            return py::make_tuple(r.alpha_rad, r.f_hz, r.cost, r.iterations);
          },
          py::arg("p0_um"), py::arg("ref_um"), py::arg("bias_um_s"),
          "One frame: (alpha_rad, f_hz, cost, iterations) of the optimised plan's first command.")
      .def("cost", &ubot::MpcPlanner::cost, py::arg("p0_um"), py::arg("ref_um"), py::arg("bias_um_s"), py::arg("u"))
      .def(
          "gradient",
          [](const ubot::MpcPlanner& p, const Eigen::Vector2d& p0, const Eigen::MatrixX2d& ref,
             const Eigen::MatrixX2d& bias, const Eigen::VectorXd& u) {
            Eigen::VectorXd g(u.size());
            Eigen::MatrixXd gn(u.size(), u.size());
            const double j = p.linearise(p0, ref, bias, u, g, gn);
            return py::make_tuple(j, g, gn);
          },
          py::arg("p0_um"), py::arg("ref_um"), py::arg("bias_um_s"), py::arg("u"),
          "(cost, exact gradient, Gauss-Newton matrix) at the plan u.")
      .def(
          "eval",
          [](const ubot::MpcPlanner& p, double a, double f) {
            const ubot::MpcEval e = p.eval(a, f);
            return py::make_tuple(Eigen::Vector2d(e.v), Eigen::Matrix2d(e.dv), e.var, Eigen::Vector2d(e.dvar));
          },
          py::arg("alpha_rad"), py::arg("f_hz"), "(v, dv/d(alpha, f), sigma^2, its gradient) as the planner sees the model.")
      .def("predict", &ubot::MpcPlanner::predict, py::arg("p0_um"), py::arg("bias_um_s"), py::arg("u"))
      .def(
          "project",
          [](const ubot::MpcPlanner& p, Eigen::VectorXd u) {
            p.project(u);
            return u;
          },
          py::arg("u"))
      .def_property_readonly("plan", [](const ubot::MpcPlanner& p) { return Eigen::VectorXd(p.plan()); })
      .def_property_readonly("last_alpha_rad", &ubot::MpcPlanner::last_alpha_rad)
      .def_property_readonly("last_f_hz", &ubot::MpcPlanner::last_f_hz)
      .def_property_readonly("route_obstacle", &ubot::MpcPlanner::route_obstacle)
      .def_property_readonly("route_side", &ubot::MpcPlanner::route_side)
      .def_property_readonly("detour_taken", &ubot::MpcPlanner::detour_taken)
      .def_property_readonly("global_taken", &ubot::MpcPlanner::global_taken)
      .def_property_readonly("barrier_taken", &ubot::MpcPlanner::barrier_taken);
}
