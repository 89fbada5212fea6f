#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include "ubot/gp_model.hpp"

namespace py = pybind11;

void bind_gp(py::module_& m) {
  m.def(
      "gp_mean",
      [](const Eigen::MatrixXd& inputs, const Eigen::VectorXd& dual_weights, const Eigen::VectorXd& length_scale,
         double constant, double y_mean, double y_std, const Eigen::MatrixXd& features) {
        ubot::GpAxis gp;
        gp.inputs = inputs;
        gp.dual_weights = dual_weights;
        gp.length_scale = length_scale;
        gp.constant = constant;
        gp.y_mean = y_mean;
        gp.y_std = y_std;
        return ubot::gp_mean(gp, features);
      },
      py::arg("inputs"), py::arg("dual_weights"), py::arg("length_scale"), py::arg("constant"), py::arg("y_mean"),
      py::arg("y_std"), py::arg("features"), "Posterior mean (µm/s) of one exported GP axis at each row of `features`.");
}
