#include "ubot/bidiagonal.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace ubot {
namespace {
void check(const Eigen::Ref<const Eigen::VectorXd>& diag, const Eigen::Ref<const Eigen::VectorXd>& sub,
           const Eigen::Ref<RowMajorMatrix>& b) {
  const Eigen::Index n = diag.size();
  if (b.rows() != n || (n > 0 && sub.size() < n - 1))
    throw std::invalid_argument("bidiagonal: the factor has " + std::to_string(n) + " rows and " +
                                std::to_string(sub.size()) + " subdiagonal entries, the right-hand side " +
                                std::to_string(b.rows()) + " rows");
}
}  // namespace

void bidiagonal_whiten(const Eigen::Ref<const Eigen::VectorXd>& diag, const Eigen::Ref<const Eigen::VectorXd>& sub,
                       Eigen::Ref<RowMajorMatrix> b) {
  check(diag, sub, b);
  const Eigen::Index n = diag.size();
  if (n == 0) return;
  b.row(0) /= diag(0);
  for (Eigen::Index i = 1; i < n; ++i) b.row(i) = (b.row(i) - sub(i - 1) * b.row(i - 1)) / diag(i);
}

void bidiagonal_solve(const Eigen::Ref<const Eigen::VectorXd>& diag, const Eigen::Ref<const Eigen::VectorXd>& sub,
                      Eigen::Ref<RowMajorMatrix> b) {
  bidiagonal_whiten(diag, sub, b);
  const Eigen::Index n = diag.size();
  if (n == 0) return;
  b.row(n - 1) /= diag(n - 1);
  for (Eigen::Index i = n - 2; i >= 0; --i) b.row(i) = (b.row(i) - sub(i) * b.row(i + 1)) / diag(i);
}

WhitenedMoments whitened_moments(const Eigen::Ref<const Eigen::VectorXd>& diag,
                                 const Eigen::Ref<const Eigen::VectorXd>& sub, const Eigen::Ref<const RowMajorMatrix>& phi,
                                 Eigen::Index m, const Eigen::Ref<const RowMajorMatrix>& y,
                                 const Eigen::Ref<const Eigen::VectorXi>& chain_group, int n_groups) {
  const Eigen::Index n = diag.size(), k = y.cols();
  if (phi.rows() != n || y.rows() != n || chain_group.size() != n || (n > 0 && sub.size() < n - 1) || m < 0 ||
      m > phi.cols() || n_groups < 1)
    throw std::invalid_argument("whitened_moments: shapes disagree (rows: factor " + std::to_string(n) + ", phi " +
                                std::to_string(phi.rows()) + ", y " + std::to_string(y.rows()) + ", groups " +
                                std::to_string(chain_group.size()) + "; m " + std::to_string(m) + " of " +
                                std::to_string(phi.cols()) + " columns)");
  WhitenedMoments out;
  out.gram.assign(n_groups, Eigen::MatrixXd::Zero(m, m));
  out.proj.assign(n_groups, Eigen::MatrixXd::Zero(m, k));
  out.yry = Eigen::VectorXd::Zero(k);
  // a block of whitened rows [z | w]; its rows run over one group (a group change flushes)
  constexpr Eigen::Index kBlock = 256;
  RowMajorMatrix block(kBlock, m + k);
  Eigen::RowVectorXd prev = Eigen::RowVectorXd::Zero(m + k);
  Eigen::Index used = 0;
  int block_group = -1;
  auto flush = [&]() {
    if (used == 0) return;
    const auto b = block.topRows(used);
    out.yry += b.rightCols(k).cwiseAbs2().colwise().sum().transpose();
    if (block_group >= 0) {
      out.gram[block_group].selfadjointView<Eigen::Lower>().rankUpdate(b.leftCols(m).transpose());
      out.proj[block_group].noalias() += b.leftCols(m).transpose() * b.rightCols(k);
    }
    used = 0;
  };
  for (Eigen::Index i = 0; i < n; ++i) {
    int g = chain_group(i);
    if (g >= n_groups) throw std::invalid_argument("whitened_moments: chain group " + std::to_string(g) + " of row " +
                                                   std::to_string(i) + " is not below n_groups " + std::to_string(n_groups));
    if (g < 0) g = -1;
    if (g != block_group || used == kBlock) {
      flush();
      block_group = g;
    }
    auto row = block.row(used++);
    row.head(m) = phi.row(i).head(m);
    row.tail(k) = y.row(i);
    if (i > 0) row -= sub(i - 1) * prev;
    row /= diag(i);
    prev = row;
  }
  flush();
  for (auto& gm : out.gram) gm.triangularView<Eigen::StrictlyUpper>() = gm.transpose();
  return out;
}

std::vector<std::vector<Eigen::MatrixXd>> band_weighted_moments(
    const Eigen::Ref<const Eigen::VectorXd>& diag, const Eigen::Ref<const Eigen::VectorXd>& sub,
    const Eigen::Ref<const RowMajorMatrix>& phi, Eigen::Index m, const Eigen::Ref<const RowMajorMatrix>& y,
    const Eigen::Ref<const Eigen::VectorXi>& chain_group, int n_groups, const Eigen::Ref<const Eigen::MatrixXd>& basis_diag,
    const Eigen::Ref<const Eigen::MatrixXd>& basis_off) {
  const Eigen::Index n = diag.size(), k = y.cols(), c = m + k, terms = basis_diag.cols();
  if (phi.rows() != n || y.rows() != n || chain_group.size() != n || (n > 0 && sub.size() < n - 1) || m < 0 ||
      m > phi.cols() || n_groups < 1 || basis_diag.rows() != n || basis_off.cols() != terms ||
      basis_off.rows() != std::max<Eigen::Index>(n - 1, 0))
    throw std::invalid_argument("band_weighted_moments: shapes disagree (rows: factor " + std::to_string(n) +
                                ", phi " + std::to_string(phi.rows()) + ", y " + std::to_string(y.rows()) +
                                ", groups " + std::to_string(chain_group.size()) + ", basis " +
                                std::to_string(basis_diag.rows()) + " and " + std::to_string(basis_off.rows()) + ")");
  RowMajorMatrix u(n, c);
  u.leftCols(m) = phi.leftCols(m);
  u.rightCols(k) = y;
  bidiagonal_solve(diag, sub, u);
  std::vector<std::vector<Eigen::MatrixXd>> out(terms, std::vector<Eigen::MatrixXd>(n_groups + 1, Eigen::MatrixXd::Zero(c, c)));
  // runs of one group, at most kBlock rows: each a few matrix products
  constexpr Eigen::Index kBlock = 512;
  Eigen::Index start = 0;
  while (start < n) {
    const int g0 = chain_group(start);
    Eigen::Index end = start + 1;
    while (end < n && end - start < kBlock && chain_group(end) == g0) ++end;
    if (g0 >= n_groups)
      throw std::invalid_argument("band_weighted_moments: chain group " + std::to_string(g0) + " of row " +
                                  std::to_string(start) + " is not below n_groups " + std::to_string(n_groups));
    const int slot = g0 < 0 ? n_groups : g0;
    const Eigen::Index len = end - start, len_off = std::min(end, n - 1) - start;  // rows with a successor
    const auto ub = u.middleRows(start, len);
    for (Eigen::Index j = 0; j < terms; ++j) {
      Eigen::MatrixXd& acc = out[j][slot];
      acc.noalias() += ub.transpose() * (basis_diag.col(j).segment(start, len).asDiagonal() * ub);
      if (len_off > 0) {
        const Eigen::MatrixXd cross = u.middleRows(start, len_off).transpose() *
                                      (basis_off.col(j).segment(start, len_off).asDiagonal() * u.middleRows(start + 1, len_off));
        acc += cross + cross.transpose();
      }
    }
    start = end;
  }
  return out;
}

}  // namespace ubot
