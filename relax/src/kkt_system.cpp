#include "kkt_system.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace gwsim::relax::detail {

namespace {

// Upper triangle, by column, rows strictly ascending within a column.
bool in_csc_order(const std::vector<std::pair<int, int>>& entries) {
  for (std::size_t k = 0; k < entries.size(); ++k) {
    const auto [r, c] = entries[k];
    if (r > c) return false;
    if (k > 0 && !(entries[k - 1].second < c || (entries[k - 1].second == c && entries[k - 1].first < r))) return false;
  }
  return true;
}

// Into CSC order: bucketed by column, then each column's few rows sorted (a general sort of the
// whole list cost 2% of a 50-segment relaxation), duplicates dropped.
void to_csc_order(int size, std::vector<std::pair<int, int>>& entries) {
  std::vector<std::size_t> start(static_cast<std::size_t>(size) + 1, 0);
  for (auto& e : entries) {
    if (e.first > e.second) std::swap(e.first, e.second);
    ++start[static_cast<std::size_t>(e.second) + 1];
  }
  for (int c = 0; c < size; ++c) start[c + 1] += start[c];
  std::vector<std::pair<int, int>> by_column(entries.size());
  {
    std::vector<std::size_t> next(start.begin(), start.end() - 1);
    for (const auto& e : entries) by_column[next[static_cast<std::size_t>(e.second)]++] = e;
  }
  for (int c = 0; c < size; ++c) {
    const auto first = by_column.begin() + static_cast<std::ptrdiff_t>(start[c]);
    const auto last = by_column.begin() + static_cast<std::ptrdiff_t>(start[c + 1]);
    std::sort(first, last);  // one column: by row
  }
  by_column.erase(std::unique(by_column.begin(), by_column.end()), by_column.end());
  entries.swap(by_column);
}

}  // namespace

KktSystem::KktSystem(int size, std::vector<std::pair<int, int>> entries) : size_(size) {
  // Column-major, rows ascending: the CSC order CHOLMOD wants (a caller that builds its entries
  // in that order saves the sort and its copies: a 1000-segment relaxation spent 1.5% there).
  if (!in_csc_order(entries)) to_csc_order(size, entries);
  band_ = 0;
  for (const auto& e : entries) band_ = std::max(band_, e.second - e.first);

  start_cholmod();
  matrix_ = cholmod_allocate_sparse(size, size, entries.size(), /*sorted=*/1, /*packed=*/1, /*stype=*/1,
                                    CHOLMOD_REAL, &common_);
  if (matrix_ == nullptr) throw std::bad_alloc();
  auto* colp = static_cast<int*>(matrix_->p);
  auto* rowi = static_cast<int*>(matrix_->i);
  values_ = static_cast<double*>(matrix_->x);
  lookup_storage_.assign(static_cast<std::size_t>(size) * (band_ + 1), -1);
  lookup_ = lookup_storage_.data();
  std::size_t k = 0;
  for (int c = 0; c < size; ++c) {
    colp[c] = static_cast<int>(k);
    while (k < entries.size() && entries[k].second == c) {
      rowi[k] = entries[k].first;
      lookup_storage_[static_cast<std::size_t>(c) * (band_ + 1) + static_cast<std::size_t>(c - entries[k].first)] =
          static_cast<std::int32_t>(k);
      ++k;
    }
  }
  colp[size] = static_cast<int>(k);
  clear_values();
  factor_ = cholmod_analyze(matrix_, &common_);
  if (factor_ == nullptr) throw std::runtime_error("cholmod_analyze failed");
  // For twins: the analysis alone (a few arrays of n), where a copy of factor_ once it holds a
  // factorisation would copy all of it.
  symbolic_ = cholmod_copy_factor(factor_, &common_);
  if (symbolic_ == nullptr) throw std::bad_alloc();
  allocate_solve_work();
}

KktSystem::KktSystem(const KktSystem& other, SamePattern)
    : size_(other.size_), band_(other.band_), lookup_(other.lookup_) {
  if (other.is_twin()) throw std::logic_error("KktSystem: a twin of a twin (make it from the original)");
  start_cholmod();
  // The original's column pointers and row indices, with values of its own.
  twin_header_ = *other.matrix_;
  twin_values_.assign(static_cast<std::size_t>(static_cast<const int*>(other.matrix_->p)[size_]), 0.0);
  twin_header_.x = twin_values_.data();
  matrix_ = &twin_header_;
  values_ = twin_values_.data();
  factor_ = cholmod_copy_factor(other.symbolic_, &common_);
  if (factor_ == nullptr) throw std::bad_alloc();
  allocate_solve_work();
}

void KktSystem::start_cholmod() {
  cholmod_start(&common_);
  common_.print = 0;
  common_.error_handler = nullptr;
  common_.supernodal = CHOLMOD_SIMPLICIAL;  // LDL^T of a quasi-definite matrix: simplicial only
  common_.final_ll = 0;
  common_.nmethods = 1;
  common_.method[0].ordering = CHOLMOD_NATURAL;  // unknowns are interleaved along the chain already
  common_.postorder = 0;
}

void KktSystem::allocate_solve_work() {
  rhs_ = cholmod_zeros(size_, 1, CHOLMOD_REAL, &common_);
  if (rhs_ == nullptr) throw std::bad_alloc();
  residual_.resize(size_);
  correction_.resize(size_);
}

KktSystem::~KktSystem() {
  cholmod_free_dense(&rhs_, &common_);
  cholmod_free_dense(&solution_, &common_);
  cholmod_free_dense(&work_y_, &common_);
  cholmod_free_dense(&work_e_, &common_);
  cholmod_free_factor(&factor_, &common_);
  cholmod_free_factor(&symbolic_, &common_);
  if (!is_twin()) cholmod_free_sparse(&matrix_, &common_);
  cholmod_finish(&common_);
}

void KktSystem::clear_values() { std::fill(values_, values_ + static_cast<int*>(matrix_->p)[size_], 0.0); }

void KktSystem::copy_values_from(const KktSystem& other) {
  std::memcpy(values_, other.values_, sizeof(double) * static_cast<std::size_t>(static_cast<int*>(matrix_->p)[size_]));
}

bool KktSystem::factorize() {
  if (!cholmod_factorize(matrix_, factor_, &common_)) return false;
  if (common_.status != CHOLMOD_OK || factor_->minor < factor_->n) return false;
  // A tiny or non-finite pivot means the step would be garbage.
  const auto* d = static_cast<const double*>(factor_->x);
  const auto* lp = static_cast<const int*>(factor_->p);
  negative_pivots_ = 0;
  for (int j = 0; j < size_; ++j) {
    const double dj = d[lp[j]];
    if (!std::isfinite(dj) || dj == 0.0) return false;
    negative_pivots_ += dj < 0 ? 1 : 0;
  }
  return true;
}

void KktSystem::solve_once(const std::vector<double>& b, std::vector<double>& x) {
  std::memcpy(rhs_->x, b.data(), sizeof(double) * static_cast<std::size_t>(size_));
  if (!cholmod_solve2(CHOLMOD_A, factor_, rhs_, nullptr, &solution_, nullptr, &work_y_, &work_e_, &common_))
    throw std::runtime_error("cholmod_solve2 failed");
  x.resize(size_);
  std::memcpy(x.data(), solution_->x, sizeof(double) * static_cast<std::size_t>(size_));
}

void KktSystem::multiply(const std::vector<double>& x, const std::vector<double>& shift, std::vector<double>& y) const {
  const auto* colp = static_cast<const int*>(matrix_->p);
  const auto* rowi = static_cast<const int*>(matrix_->i);
  y.assign(size_, 0.0);
  // Each column's rows ascend and end on the diagonal (every diagonal entry is present).
  for (int c = 0; c < size_; ++c) {
    const int diagonal = colp[c + 1] - 1;
    const double xc = x[c];
    double yc = y[c];
    for (int k = colp[c]; k < diagonal; ++k) {
      const int r = rowi[k];
      const double v = values_[k];
      y[r] += v * xc;
      yc += v * x[r];
    }
    yc += values_[diagonal] * xc;
    y[c] = yc + shift[c] * xc;
  }
}

void KktSystem::solve(const std::vector<double>& b, std::vector<double>& x, const std::vector<double>& shift,
                      int refinement_steps) {
  solve_once(b, x);
  for (int s = 0; s < refinement_steps; ++s) {
    multiply(x, shift, residual_);
    for (int i = 0; i < size_; ++i) residual_[i] = b[i] - residual_[i];
    solve_once(residual_, correction_);
    for (int i = 0; i < size_; ++i) x[i] += correction_[i];
  }
}

}  // namespace gwsim::relax::detail
