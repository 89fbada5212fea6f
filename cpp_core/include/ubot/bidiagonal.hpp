// Solves with the Cholesky factor of a tridiagonal covariance (the learner's noise model):
// L lower bidiagonal, diagonal d (n), subdiagonal s (n - 1). The right-hand sides are the
// rows of a row-major (n, k) matrix, so each step of the recurrence is one contiguous row:
// LAPACK's dtbtrs walks the band once per column, ~10x slower for k ~ 30 at n ~ 1e5.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <vector>

namespace ubot {

using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// b <- L^-1 b.
void bidiagonal_whiten(const Eigen::Ref<const Eigen::VectorXd>& diag, const Eigen::Ref<const Eigen::VectorXd>& sub,
                       Eigen::Ref<RowMajorMatrix> b);
// b <- L^-T L^-1 b (the tridiagonal matrix's inverse applied to b).
void bidiagonal_solve(const Eigen::Ref<const Eigen::VectorXd>& diag, const Eigen::Ref<const Eigen::VectorXd>& sub,
                      Eigen::Ref<RowMajorMatrix> b);

// The whitened moments of the learner's noise statistics, without forming L^-1 [phi | y]:
// with Z = L^-1 phi[:, :m] and W = L^-1 y, gram[g] = sum of z_i z_i^T and proj[g] = sum of
// z_i w_i^T over the rows i whose chain_group is g, and yry = sum over all rows of w_i^2.
// Rows are whitened a block at a time and summed by matrix products.
struct WhitenedMoments {
  std::vector<Eigen::MatrixXd> gram;  // n_groups of (m, m)
  std::vector<Eigen::MatrixXd> proj;  // n_groups of (m, k)
  Eigen::VectorXd yry;                // (k)
};
WhitenedMoments whitened_moments(const Eigen::Ref<const Eigen::VectorXd>& diag,
                                 const Eigen::Ref<const Eigen::VectorXd>& sub, const Eigen::Ref<const RowMajorMatrix>& phi,
                                 Eigen::Index m, const Eigen::Ref<const RowMajorMatrix>& y,
                                 const Eigen::Ref<const Eigen::VectorXi>& chain_group, int n_groups);

// The same with row i's features mixed from two rows of a source, as a lagged command mixes
// the commands of two frames: ca_i source[ia_i] + cb_i source[ib_i] (never formed as a whole).
struct MixedRows {
  Eigen::Ref<const RowMajorMatrix> source;
  Eigen::Ref<const Eigen::Matrix<int64_t, Eigen::Dynamic, 1>> ia, ib;
  Eigen::Ref<const Eigen::VectorXd> ca, cb;
};
WhitenedMoments whitened_moments(const Eigen::Ref<const Eigen::VectorXd>& diag,
                                 const Eigen::Ref<const Eigen::VectorXd>& sub, const MixedRows& rows, Eigen::Index m,
                                 const Eigen::Ref<const RowMajorMatrix>& y,
                                 const Eigen::Ref<const Eigen::VectorXi>& chain_group, int n_groups);

// The moments the noise gradient needs: with U = (L L^T)^-1 [phi[:, :m] | y] (c = m + k
// columns) and the tridiagonal basis matrices R_j (diagonals basis_diag.col(j), first
// off-diagonals basis_off.col(j)), out[j][g] = sum over the rows i of chain group g of
// bd_ji u_i u_i^T + bo_ji (u_i u_{i+1}^T + u_{i+1} u_i^T): U^T R_j U split by group, with
// rows of group < 0 in the last slot (n_groups + 1 slots). A row's off-diagonal term goes
// to its own group: the learner's chains never cross groups, so bo_ji = 0 where they change.
std::vector<std::vector<Eigen::MatrixXd>> band_weighted_moments(
    const Eigen::Ref<const Eigen::VectorXd>& diag, const Eigen::Ref<const Eigen::VectorXd>& sub,
    const Eigen::Ref<const RowMajorMatrix>& phi, Eigen::Index m, const Eigen::Ref<const RowMajorMatrix>& y,
    const Eigen::Ref<const Eigen::VectorXi>& chain_group, int n_groups, const Eigen::Ref<const Eigen::MatrixXd>& basis_diag,
    const Eigen::Ref<const Eigen::MatrixXd>& basis_off);

}  // namespace ubot
