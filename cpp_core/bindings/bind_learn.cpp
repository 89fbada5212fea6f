// The learner's O(N) noise passes (ubot.learn.structured), on ubot/bidiagonal.hpp, and its
// per-axis likelihood at fixed f (ubot/circle_gp.hpp).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cstdint>
#include <vector>

#include "ubot/bidiagonal.hpp"
#include "ubot/circle_gp.hpp"

namespace py = pybind11;

namespace {
// factor: LAPACK's lower band layout of a bidiagonal Cholesky factor, (2, n): row 0 the
// diagonal, row 1 the subdiagonal (its last entry unused).
using Band = Eigen::Ref<const Eigen::Matrix<double, 2, Eigen::Dynamic, Eigen::RowMajor>>;

py::tuple moments_to_python(const ubot::WhitenedMoments& r, Eigen::Index m, Eigen::Index k_cols) {
  const auto n_groups = static_cast<py::ssize_t>(r.gram.size());
  const auto k = static_cast<py::ssize_t>(k_cols), mm = static_cast<py::ssize_t>(m);
  py::array_t<double> gram({n_groups, mm, mm});
  py::array_t<double> proj({n_groups, mm, k});
  auto gv = gram.mutable_unchecked<3>();
  auto pv = proj.mutable_unchecked<3>();
  for (py::ssize_t g = 0; g < n_groups; ++g) {
    // Eigen's matrices are column-major: element by element into the C-order arrays
    for (py::ssize_t a = 0; a < mm; ++a) {
      for (py::ssize_t b = 0; b < mm; ++b) gv(g, a, b) = r.gram[g](a, b);
      for (py::ssize_t b = 0; b < k; ++b) pv(g, a, b) = r.proj[g](a, b);
    }
  }
  return py::make_tuple(gram, proj, Eigen::VectorXd(r.yry));
}
}  // namespace

void bind_learn(py::module_& m) {
  m.def(
      "whitened_moments",
      [](const Band& factor, const Eigen::Ref<const ubot::RowMajorMatrix>& phi, Eigen::Index m,
         const Eigen::Ref<const ubot::RowMajorMatrix>& y, const Eigen::Ref<const Eigen::VectorXi>& chain_group,
         int n_groups) {
        ubot::WhitenedMoments r;
        {
          py::gil_scoped_release release;
          const Eigen::VectorXd diag = factor.row(0).transpose(), sub = factor.row(1).transpose();
          r = ubot::whitened_moments(diag, sub, phi, m, y, chain_group, n_groups);
        }
        return moments_to_python(r, m, y.cols());
      },
      py::arg("factor"), py::arg("phi"), py::arg("m"), py::arg("y"), py::arg("chain_group"), py::arg("n_groups"),
      "(gram (n_groups, m, m), proj (n_groups, m, k), yry (k)) of Z = L^-1 phi[:, :m] and W = L^-1 y: the sums of "
      "z z^T and z w^T over the rows of each chain group (rows of group < 0 in neither), and of w^2 over all rows.");
  m.def(
      "whitened_moments_mixed",
      [](const Band& factor, const Eigen::Ref<const ubot::RowMajorMatrix>& source,
         const Eigen::Ref<const Eigen::Matrix<int64_t, Eigen::Dynamic, 1>>& ia, const Eigen::Ref<const Eigen::VectorXd>& ca,
         const Eigen::Ref<const Eigen::Matrix<int64_t, Eigen::Dynamic, 1>>& ib, const Eigen::Ref<const Eigen::VectorXd>& cb,
         Eigen::Index m, const Eigen::Ref<const ubot::RowMajorMatrix>& y,
         const Eigen::Ref<const Eigen::VectorXi>& chain_group, int n_groups) {
        ubot::WhitenedMoments r;
        {
          py::gil_scoped_release release;
          const Eigen::VectorXd diag = factor.row(0).transpose(), sub = factor.row(1).transpose();
          r = ubot::whitened_moments(diag, sub, ubot::MixedRows{source, ia, ib, ca, cb}, m, y, chain_group, n_groups);
        }
        return moments_to_python(r, m, y.cols());
      },
      py::arg("factor"), py::arg("source"), py::arg("ia"), py::arg("ca"), py::arg("ib"), py::arg("cb"), py::arg("m"),
      py::arg("y"), py::arg("chain_group"), py::arg("n_groups"),
      "whitened_moments of the rows ca[i] source[ia[i]] + cb[i] source[ib[i]] (int64 indices), never formed as a whole.");
  m.def(
      "band_weighted_moments",
      [](const Band& factor, const Eigen::Ref<const ubot::RowMajorMatrix>& phi, Eigen::Index m,
         const Eigen::Ref<const ubot::RowMajorMatrix>& y, const Eigen::Ref<const Eigen::VectorXi>& chain_group,
         int n_groups, const Eigen::Ref<const Eigen::MatrixXd>& basis_diag,
         const Eigen::Ref<const Eigen::MatrixXd>& basis_off) {
        std::vector<std::vector<Eigen::MatrixXd>> r;
        {
          py::gil_scoped_release release;
          const Eigen::VectorXd diag = factor.row(0).transpose(), sub = factor.row(1).transpose();
          r = ubot::band_weighted_moments(diag, sub, phi, m, y, chain_group, n_groups, basis_diag, basis_off);
        }
        const auto c = static_cast<py::ssize_t>(m + y.cols());
        py::array_t<double> out({static_cast<py::ssize_t>(r.size()), static_cast<py::ssize_t>(n_groups + 1), c, c});
        double* dst = out.mutable_data();
        for (const auto& term : r)
          for (const auto& mat : term) {  // symmetric: column-major storage is the C-order layout
            std::copy(mat.data(), mat.data() + mat.size(), dst);
            dst += mat.size();
          }
        return out;
      },
      py::arg("factor"), py::arg("phi"), py::arg("m"), py::arg("y"), py::arg("chain_group"), py::arg("n_groups"),
      py::arg("basis_diag"), py::arg("basis_off"),
      "(terms, n_groups + 1, c, c): U^T R_j U by chain group (the last slot: rows of group < 0), U = R^-1 [phi[:, :m] | "
      "y], R = L L^T, R_j the tridiagonal bases (columns of basis_diag (n, terms) and basis_off (n - 1, terms)).");
  m.def(
      "circle_axis_lml",
      [](const Eigen::Ref<const Eigen::MatrixXd>& gram, const Eigen::Ref<const Eigen::VectorXd>& proj, double yry,
         double logdet_r, double n_rows, double amplitude, double length_scale, int n_harmonics,
         bool grad) -> py::tuple {
        const ubot::CircleAxisFit r =
            ubot::circle_axis_lml(gram, proj, yry, logdet_r, n_rows, amplitude, length_scale, n_harmonics, grad);
        if (!r.positive_definite) return py::make_tuple(false, py::none(), py::none(), py::none(), py::none(), py::none());
        return py::make_tuple(true, r.lml, Eigen::VectorXd(r.grad), r.sqrt_lam, r.chol, r.mean_u);
      },
      py::arg("gram"), py::arg("proj"), py::arg("yry"), py::arg("logdet_r"), py::arg("n_rows"), py::arg("amplitude"),
      py::arg("length_scale"), py::arg("n_harmonics"), py::arg("grad") = true,
      "(positive_definite, lml, grad (2), sqrt_lam (m), chol (m, m), mean_u (m)) of one axis of the circle-kernel GP at "
      "fixed f from its whitened moments (m = 2 n_harmonics + 1); the rest None if A is not positive definite.");
  m.def("scaled_bessel", &ubot::scaled_bessel, py::arg("n_max"), py::arg("kappa"),
        "e^-kappa I_j(kappa), j = 0 .. n_max, normalised so that e^-kappa (I_0 + 2 sum I_j) = 1.");
}
