#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "ubot/mismatch_model.hpp"

namespace py = pybind11;

void bind_model(py::module_& m) {
  py::register_exception<ubot::ModelError>(m, "ModelError", PyExc_ValueError);

  py::class_<ubot::MismatchModel>(m, "Model", "The learned model read from a ubot model file (C++ core).")
      .def_static("load", &ubot::load_model_file, py::arg("path"), "Load and validate a model file.")
      .def_static("parse", &ubot::parse_model, py::arg("text"), py::arg("where") = "<model>",
                  "Parse and validate model JSON text.")
      .def_readonly("a0_hat_um", &ubot::MismatchModel::a0_hat_um)
      .def_readonly("gamma_rad", &ubot::MismatchModel::gamma_rad)
      .def_property_readonly("drift_hat_um_s", [](const ubot::MismatchModel& s) { return Eigen::Vector2d(s.drift_hat_um_s); })
      .def_property_readonly("f_train_hz", [](const ubot::MismatchModel& s) { return std::make_pair(s.f_train_min_hz, s.f_train_max_hz); })
      .def_property_readonly("f_is_input", &ubot::MismatchModel::f_is_input)
      .def_property_readonly("f_fixed_hz", &ubot::MismatchModel::f_fixed_hz)
      .def_property_readonly("n_points", &ubot::MismatchModel::n_terms,
                             "terms of the x axis' mean: support points (v1) or feature weights (v2)")
      .def_readonly("version", &ubot::MismatchModel::version)
      .def_readonly("lag_s", &ubot::MismatchModel::lag_s)
      .def("set_mean_weights", &ubot::MismatchModel::set_mean_weights, py::arg("axis"), py::arg("weights"),
           "Version 2: replace an axis' posterior mean weights (online learning), O(M). Solvers built "
           "before keep their tables: build them again.")
      .def(
          "set_drift",
          [](ubot::MismatchModel& s, const Eigen::Vector2d& drift_um_s) {
            if (!drift_um_s.allFinite()) throw std::invalid_argument("set_drift: drift_um_s must be finite");
            s.drift_hat_um_s = drift_um_s;
          },
          py::arg("drift_um_s"),
          "Replace the drift D_hat (um/s; online learning of a drift that changes). Solvers built before "
          "keep their tables: build them again.")
      .def("prepare_std", &ubot::MismatchModel::prepare_std, py::call_guard<py::gil_scoped_release>(),
           "Factorise the GP covariances (O(N^3)) so std is available.")
      .def_property_readonly("has_std", &ubot::MismatchModel::has_std)
      .def(
          "predict",
          [](const ubot::MismatchModel& s, const Eigen::VectorXd& alpha, const Eigen::VectorXd& f, bool with_std,
             bool include_noise) {
            if (alpha.size() != f.size()) throw std::invalid_argument("predict: alpha and f differ in length");
            if (with_std && !s.has_std()) throw std::invalid_argument("predict: call prepare_std() first");
            Eigen::MatrixXd mean(alpha.size(), 2), sd(with_std ? alpha.size() : 0, 2);
            {
              py::gil_scoped_release release;
              Eigen::MatrixXd feats(alpha.size(), s.features.dims());
              for (Eigen::Index i = 0; i < alpha.size(); ++i) {
                mean.row(i) = s.gp_mean(alpha(i), f(i)).transpose();  // zero where f <= 0
                feats.row(i) = s.features(alpha(i), f(i)).transpose();
              }
              if (with_std && s.structured()) {
                for (Eigen::Index i = 0; i < alpha.size(); ++i) {
                  sd.row(i) = (f(i) > 0 ? s.std_latent(alpha(i), f(i)) : Eigen::Vector2d::Zero()).transpose();
                  if (include_noise) {
                    sd.row(i) = (sd.row(i).array().square() +
                                 Eigen::Array2d(s.spectral[0].observation_var, s.spectral[1].observation_var).transpose())
                                    .sqrt();
                  }
                }
              } else if (with_std) {
                for (int k = 0; k < 2; ++k) {
                  Eigen::ArrayXd var = s.axes[k].latent_variance_batch(feats).array();
                  var = (f.array() > 0).select(var, 0.0);  // field off: no learned error
                  if (include_noise) var += s.axes[k].noise_variance();
                  sd.col(k) = var.sqrt().matrix();
                }
              }
            }
            return py::make_tuple(mean, sd);
          },
          py::arg("alpha"), py::arg("f"), py::arg("with_std") = false, py::arg("include_noise") = false,
          "GP velocity error (N, 2) µm/s and, if asked, its std: latent, or with the white noise "
          "(= scikit-learn's predict(return_std=True)).")
      .def(
          "velocity",
          [](const ubot::MismatchModel& s, const Eigen::VectorXd& alpha, const Eigen::VectorXd& f) {
            if (alpha.size() != f.size()) throw std::invalid_argument("velocity: alpha and f differ in length");
            Eigen::MatrixXd v(alpha.size(), 2);
            for (Eigen::Index i = 0; i < alpha.size(); ++i) v.row(i) = s.velocity(alpha(i), f(i)).transpose();
            return v;
          },
          py::arg("alpha"), py::arg("f"), "Full learned-model velocity (N, 2) µm/s.")
      .def(
          "velocity_derivs",
          [](const ubot::MismatchModel& s, double a, double f) {
            const ubot::VelocityDerivs d = s.velocity_derivs(a, f);
            py::dict out;
            out["v"] = Eigen::Vector2d(d.v);
            out["dv_da"] = Eigen::Vector2d(d.dv_da);
            out["d2v_da2"] = Eigen::Vector2d(d.d2v_da2);
            out["dv_df"] = Eigen::Vector2d(d.dv_df);
            out["d2v_df2"] = Eigen::Vector2d(d.d2v_df2);
            out["d2v_dadf"] = Eigen::Vector2d(d.d2v_dadf);
            return out;
          },
          py::arg("alpha"), py::arg("f"), "Velocity and its derivatives along alpha and f.");
}
