#pragma once
// The banded KKT matrix of the relaxation and its CHOLMOD LDL^T factorisation (internal).

#include <cholmod.h>

#include <cstdint>
#include <utility>
#include <vector>

namespace gwsim::relax::detail {

/// A symmetric matrix with a fixed sparsity pattern (upper triangle, CSC) whose values are
/// refilled each iteration. The symbolic analysis (cholmod_analyze) is done once in the
/// constructor; factorize() is the numeric LDL^T factorisation on the current values.
class KktSystem {
 public:
  /// `entries`: (row, col) pairs of either triangle, diagonal included, duplicates allowed;
  /// already in CSC order (upper triangle, by column, rows ascending, no duplicates) they are
  /// taken as they are. Precondition: every diagonal entry is present.
  KktSystem(int size, std::vector<std::pair<int, int>> entries);
  /// A second system on `other`'s pattern (its values zero): the pattern and the slots are
  /// shared and the symbolic analysis copied, so this costs no analysis. `other` must outlive
  /// it and must not be a twin itself (std::logic_error).
  struct SamePattern {};
  KktSystem(const KktSystem& other, SamePattern);
  ~KktSystem();
  KktSystem(const KktSystem&) = delete;
  KktSystem& operator=(const KktSystem&) = delete;

  int size() const { return size_; }
  void clear_values();
  /// Copies the values of `other`, which must have been built from the same entries.
  void copy_values_from(const KktSystem& other);
  /// The value slot of entry (r, c) (either order). Precondition: in the pattern.
  double& at(int r, int c) { return values_[slot(r, c)]; }
  /// Where entry (r, c) (either order) sits in values(): fixed for the pattern's lifetime.
  int slot(int r, int c) const {
    if (r > c) std::swap(r, c);
    return lookup_[static_cast<std::size_t>(c) * (band_ + 1) + static_cast<std::size_t>(c - r)];
  }
  double* values() { return values_; }
  /// Numeric LDL^T of the current values. False when CHOLMOD reports a zero pivot or an error.
  bool factorize();
  /// Negative pivots of the last successful factorisation (its inertia: a quasi-definite KKT
  /// matrix with m constraint rows has exactly m when the Hessian is positive definite on the
  /// constraints' null space).
  int negative_pivots() const { return negative_pivots_; }
  /// x = K^{-1} b with `refinement_steps` steps of iterative refinement against K + diag(shift)
  /// (the unregularised matrix: shift undoes the -eps put on the constraint diagonal).
  void solve(const std::vector<double>& b, std::vector<double>& x, const std::vector<double>& shift,
             int refinement_steps);
  /// y = (K + diag(shift)) x.
  void multiply(const std::vector<double>& x, const std::vector<double>& shift, std::vector<double>& y) const;

 private:
  void solve_once(const std::vector<double>& b, std::vector<double>& x);
  void start_cholmod();        // common_ with this system's settings (both constructors)
  void allocate_solve_work();  // rhs_ and the refinement vectors
  bool is_twin() const { return matrix_ == &twin_header_; }

  int size_ = 0;
  int band_ = 0;
  int negative_pivots_ = 0;
  const std::int32_t* lookup_ = nullptr;  // (col, col - row) -> index into values_ (lookup_storage_ or the original's)
  std::vector<std::int32_t> lookup_storage_;
  cholmod_common common_{};
  cholmod_sparse* matrix_ = nullptr;  // a twin's: twin_header_, on the original's columns and rows
  cholmod_sparse twin_header_{};
  std::vector<double> twin_values_;
  cholmod_factor* factor_ = nullptr;
  cholmod_factor* symbolic_ = nullptr;  // the analysis, for twins (an original's only)
  cholmod_dense* rhs_ = nullptr;
  cholmod_dense* solution_ = nullptr;
  cholmod_dense* work_y_ = nullptr;
  cholmod_dense* work_e_ = nullptr;
  double* values_ = nullptr;  // matrix_->x
  std::vector<double> residual_, correction_;
};

}  // namespace gwsim::relax::detail
