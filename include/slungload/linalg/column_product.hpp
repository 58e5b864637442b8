#pragma once
// Small fixed-size products for the Riccati step, written so that the compiler keeps one
// output column in registers.
//
//   column_product(A, B, C)      C  = A B       (R x K times K x Cn)
//   column_product_add(A, B, C)  C += A B
//
// Each column of C is accumulated as  c_j = sum_k A(:, k) B(k, j): the R entries of c_j stay
// in registers over the K terms (13 SSE2 registers for R = 26 in double, 26 of the Cortex-M7's
// 32 single-precision registers in float), each term one contiguous load of A's column, one
// broadcast of B(k, j) and R multiply-adds. Eigen's coefficient-based lazyProduct reloads and
// re-broadcasts per packet of the result, and its blocked GEMM packs both operands first: for
// the 26 x 13 x 28 product of the backward pass this form took 2.3 us against 4.1 us (lazy)
// and 5.1 us (GEMM) in a micro-benchmark on this machine, and it has no heap path at all.
// A is read by columns: pass column-major operands (or contiguous column blocks of them);
// for a transposed operand, copy the transpose first. Results are the same sums in the same
// order as the naive k loop, so they do not depend on the instruction set.
#include <type_traits>
#include <utility>

#include <Eigen/Core>

namespace slungload {
namespace linalg {

/// C (+)= A B for fixed sizes (A: R x K, B: K x Cn, C: R x Cn; Eigen matrices or blocks).
/// C is a forwarding reference: a matrix (lvalue) or a block expression (rvalue).
template <bool kAdd, typename DA, typename DB, typename OutC>
inline void column_product_impl(const Eigen::MatrixBase<DA>& A, const Eigen::MatrixBase<DB>& B,
                                OutC&& C) {
  using DC = std::decay_t<OutC>;
  constexpr int R = DA::RowsAtCompileTime, K = DA::ColsAtCompileTime;
  constexpr int Cn = DB::ColsAtCompileTime;
  static_assert(R > 0 && K > 0 && Cn > 0, "column_product: fixed sizes only");
  static_assert(static_cast<int>(DB::RowsAtCompileTime) == K, "column_product: inner sizes");
  static_assert(static_cast<int>(DC::RowsAtCompileTime) == R &&
                    static_cast<int>(DC::ColsAtCompileTime) == Cn,
                "column_product: output size");
  using S = typename DA::Scalar;
  for (int j = 0; j < Cn; ++j) {
    Eigen::Matrix<S, R, 1> acc;
    int k0 = 0;
    if constexpr (kAdd) {
      acc = C.col(j);
    } else {
      acc = A.col(0) * B(0, j);
      k0 = 1;
    }
    for (int k = k0; k < K; ++k) acc += A.col(k) * B(k, j);
    C.col(j) = acc;
  }
}

/// C = A B (fixed sizes; C must not alias A or B).
template <typename DA, typename DB, typename OutC>
inline void column_product(const Eigen::MatrixBase<DA>& A, const Eigen::MatrixBase<DB>& B,
                           OutC&& C) {
  column_product_impl<false>(A, B, std::forward<OutC>(C));
}

/// C += A B (fixed sizes; C must not alias A or B).
template <typename DA, typename DB, typename OutC>
inline void column_product_add(const Eigen::MatrixBase<DA>& A, const Eigen::MatrixBase<DB>& B,
                               OutC&& C) {
  column_product_impl<true>(A, B, std::forward<OutC>(C));
}

}  // namespace linalg
}  // namespace slungload
