#include "ubot/bidiagonal.hpp"

#include <algorithm>
#include <cmath>
#include <utility>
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
// How a basis matrix R_j is summed: diagonal (bo = 0: R_j = Σ bd_i e_i e_iᵀ), differenced
// (R_j = Σ_k s_k s_kᵀ with s_k = a_{k-1} e_{k-1} - a_k e_k, a = sqrt(bd / 2), cut where bo = 0:
// tracking noise seen through velocity differences), or neither.
enum class BasisKind { kDiagonal, kDifferenced, kGeneral };

template <class D, class O>
BasisKind classify(const D& bd, const O& bo) {
  if ((bd.array() < 0.0).any()) return BasisKind::kGeneral;
  if ((bo.array() == 0.0).all()) return BasisKind::kDiagonal;
  for (Eigen::Index i = 0; i < bo.size(); ++i) {
    if (bo(i) == 0.0) continue;
    const double want = -std::sqrt(0.25 * bd(i) * bd(i + 1));
    if (std::abs(bo(i) - want) > 1e-12 * std::abs(want)) return BasisKind::kGeneral;
  }
  return BasisKind::kDifferenced;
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

namespace {
// The whitening pass of whitened_moments, with row i's features written by fill(i, head).
template <class Fill>
WhitenedMoments accumulate_whitened(const Eigen::Ref<const Eigen::VectorXd>& diag,
                                    const Eigen::Ref<const Eigen::VectorXd>& sub, Eigen::Index m, Fill&& fill,
                                    const Eigen::Ref<const RowMajorMatrix>& y,
                                    const Eigen::Ref<const Eigen::VectorXi>& chain_group, int n_groups) {
  const Eigen::Index n = diag.size(), k = y.cols();
  WhitenedMoments out;
  out.gram.assign(n_groups, Eigen::MatrixXd::Zero(m, m));
  out.proj.assign(n_groups, Eigen::MatrixXd::Zero(m, k));
  out.yry = Eigen::VectorXd::Zero(k);
  // a block of whitened rows [z | w]; its rows run over one group (a group change flushes)
  constexpr Eigen::Index kBlock = 1024;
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
    fill(i, row.head(m));
    row.tail(k) = y.row(i);
    if (i > 0) row -= sub(i - 1) * prev;
    row /= diag(i);
    prev = row;
  }
  flush();
  for (auto& gm : out.gram) gm.triangularView<Eigen::StrictlyUpper>() = gm.transpose();
  return out;
}

std::string shapes(Eigen::Index n, Eigen::Index phi_rows, Eigen::Index y_rows, Eigen::Index groups, Eigen::Index m,
                   Eigen::Index cols) {
  return "(rows: factor " + std::to_string(n) + ", features " + std::to_string(phi_rows) + ", y " +
         std::to_string(y_rows) + ", groups " + std::to_string(groups) + "; m " + std::to_string(m) + " of " +
         std::to_string(cols) + " columns)";
}
}  // namespace

WhitenedMoments whitened_moments(const Eigen::Ref<const Eigen::VectorXd>& diag,
                                 const Eigen::Ref<const Eigen::VectorXd>& sub, const Eigen::Ref<const RowMajorMatrix>& phi,
                                 Eigen::Index m, const Eigen::Ref<const RowMajorMatrix>& y,
                                 const Eigen::Ref<const Eigen::VectorXi>& chain_group, int n_groups) {
  const Eigen::Index n = diag.size();
  if (phi.rows() != n || y.rows() != n || chain_group.size() != n || (n > 0 && sub.size() < n - 1) || m < 0 ||
      m > phi.cols() || n_groups < 1)
    throw std::invalid_argument("whitened_moments: shapes disagree " +
                                shapes(n, phi.rows(), y.rows(), chain_group.size(), m, phi.cols()));
  return accumulate_whitened(
      diag, sub, m, [&](Eigen::Index i, auto head) { head = phi.row(i).head(m); }, y, chain_group, n_groups);
}

WhitenedMoments whitened_moments(const Eigen::Ref<const Eigen::VectorXd>& diag,
                                 const Eigen::Ref<const Eigen::VectorXd>& sub, const MixedRows& rows, Eigen::Index m,
                                 const Eigen::Ref<const RowMajorMatrix>& y,
                                 const Eigen::Ref<const Eigen::VectorXi>& chain_group, int n_groups) {
  const Eigen::Index n = diag.size(), n_src = rows.source.rows();
  if (rows.ia.size() != n || rows.ib.size() != n || rows.ca.size() != n || rows.cb.size() != n || y.rows() != n ||
      chain_group.size() != n || (n > 0 && sub.size() < n - 1) || m < 0 || m > rows.source.cols() || n_groups < 1)
    throw std::invalid_argument("whitened_moments: shapes disagree " +
                                shapes(n, rows.ia.size(), y.rows(), chain_group.size(), m, rows.source.cols()));
  for (Eigen::Index i = 0; i < n; ++i)
    if (rows.ia(i) < 0 || rows.ia(i) >= n_src || rows.ib(i) < 0 || rows.ib(i) >= n_src)
      throw std::invalid_argument("whitened_moments: row " + std::to_string(i) + " mixes source rows " +
                                  std::to_string(rows.ia(i)) + " and " + std::to_string(rows.ib(i)) + " of " +
                                  std::to_string(n_src));
  return accumulate_whitened(
      diag, sub, m,
      [&](Eigen::Index i, auto head) {
        head = rows.ca(i) * rows.source.row(rows.ia(i)).head(m);
        if (rows.cb(i) != 0.0) head += rows.cb(i) * rows.source.row(rows.ib(i)).head(m);
      },
      y, chain_group, n_groups);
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
  for (Eigen::Index i = 0; i < n; ++i)
    if (chain_group(i) >= n_groups)
      throw std::invalid_argument("band_weighted_moments: chain group " + std::to_string(chain_group(i)) + " of row " +
                                  std::to_string(i) + " is not below n_groups " + std::to_string(n_groups));
  // runs of one group, at most kBlock rows: each a few matrix products
  constexpr Eigen::Index kBlock = 2048;
  std::vector<std::pair<Eigen::Index, Eigen::Index>> runs;
  for (Eigen::Index start = 0; start < n;) {
    Eigen::Index end = start + 1;
    while (end < n && end - start < kBlock && chain_group(end) == chain_group(start)) ++end;
    runs.emplace_back(start, end);
    start = end;
  }
  RowMajorMatrix buf(2 * kBlock, c);
  for (Eigen::Index j = 0; j < terms; ++j) {
    const auto bd = basis_diag.col(j);
    const auto bo = basis_off.col(j);
    const BasisKind kind = classify(bd, bo);
    for (const auto& [start, end] : runs) {
      const int g = chain_group(start);
      Eigen::MatrixXd& acc = out[j][g < 0 ? n_groups : g];
      const Eigen::Index len = end - start;
      if (kind == BasisKind::kGeneral) {
        const auto ub = u.middleRows(start, len);
        acc.noalias() += ub.transpose() * (bd.segment(start, len).asDiagonal() * ub);
        const Eigen::Index len_off = std::min(end, n - 1) - start;  // rows with a successor
        if (len_off > 0) {
          const Eigen::MatrixXd cross = u.middleRows(start, len_off).transpose() *
                                        (bo.segment(start, len_off).asDiagonal() * u.middleRows(start + 1, len_off));
          acc += cross + cross.transpose();
        }
        continue;
      }
      // R_j = Σ_k s_k s_kᵀ: the Gram of the rows s_kᵀU, a rank update (a quarter of the flops)
      Eigen::Index rows = 0;
      for (Eigen::Index i = start; i < end; ++i) {
        const double a = std::sqrt(kind == BasisKind::kDiagonal ? bd(i) : 0.5 * bd(i));
        if (kind == BasisKind::kDiagonal) {
          buf.row(rows++) = a * u.row(i);
          continue;
        }
        // differenced: position k between rows k-1 and k gives a_{k-1} u_{k-1} - a_k u_k
        buf.row(rows) = -a * u.row(i);
        if (i > 0 && bo(i - 1) != 0.0) buf.row(rows) += std::sqrt(0.5 * bd(i - 1)) * u.row(i - 1);
        ++rows;
        if (i + 1 >= n || bo(i) == 0.0) buf.row(rows++) = a * u.row(i);  // the chain's last position
      }
      acc.selfadjointView<Eigen::Lower>().rankUpdate(buf.topRows(rows).transpose());
    }
    if (kind != BasisKind::kGeneral)
      for (auto& mat : out[j]) mat.triangularView<Eigen::StrictlyUpper>() = mat.transpose();
  }
  return out;
}

}  // namespace ubot
