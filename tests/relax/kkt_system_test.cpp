// The relaxation's banded KKT system (relax/src/kkt_system.h, internal): its pattern from entries
// in any order, and a twin on the same pattern with values and a factorisation of its own.
#include "kkt_system.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <utility>
#include <vector>

using gwsim::relax::detail::KktSystem;

namespace {

// A quasi-definite pattern like the relaxation's: a tridiagonal positive block of `n` unknowns
// and `m` constraint rows, each coupling two neighbouring unknowns, with -eps on their diagonal.
struct Example {
  int n = 7, m = 3;
  int size() const { return n + m; }
  std::vector<std::pair<int, int>> csc() const {  // upper triangle, by column, rows ascending
    std::vector<std::pair<int, int>> e;
    for (int c = 0; c < n; ++c) {
      if (c > 0) e.emplace_back(c - 1, c);
      e.emplace_back(c, c);
    }
    for (int k = 0; k < m; ++k) {
      const int c = n + k;
      e.emplace_back(2 * k, c);
      e.emplace_back(2 * k + 1, c);
      e.emplace_back(c, c);
    }
    return e;
  }
  // K(r, c) for the entries above.
  double value(int r, int c, double shift) const {
    if (r > c) std::swap(r, c);
    if (c < n) return r == c ? 4.0 + shift + 0.1 * c : -1.0;
    if (r == c) return -1e-3;
    return r % 2 == 0 ? 1.0 : -0.5;
  }
  void fill(KktSystem& K, double shift) const {
    K.clear_values();
    for (const auto& [r, c] : csc()) K.at(r, c) = value(r, c, shift);
  }
};

std::vector<double> residual(const KktSystem& K, const std::vector<double>& x, const std::vector<double>& b) {
  std::vector<double> y;
  K.multiply(x, std::vector<double>(x.size(), 0.0), y);
  for (std::size_t i = 0; i < y.size(); ++i) y[i] -= b[i];
  return y;
}

double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

}  // namespace

TEST(KktSystem, EntriesInAnyOrderGiveThePatternOfTheSortedOnes) {
  const Example ex;
  // Shuffled, with duplicates and lower-triangle copies of some entries.
  std::vector<std::pair<int, int>> scrambled = ex.csc();
  const std::size_t count = scrambled.size();
  for (std::size_t k = 0; k < count; k += 3) scrambled.emplace_back(scrambled[k].second, scrambled[k].first);
  for (std::size_t k = 1; k < count; k += 4) scrambled.push_back(scrambled[k]);
  std::mt19937 rng(3);
  std::shuffle(scrambled.begin(), scrambled.end(), rng);

  KktSystem sorted(ex.size(), ex.csc()), shuffled(ex.size(), scrambled);
  std::vector<int> slots;
  for (const auto& [r, c] : ex.csc()) {
    EXPECT_EQ(sorted.slot(r, c), shuffled.slot(r, c)) << r << "," << c;
    EXPECT_EQ(sorted.slot(r, c), sorted.slot(c, r));
    slots.push_back(sorted.slot(r, c));
  }
  // Every entry its own slot, all of them used.
  std::sort(slots.begin(), slots.end());
  EXPECT_EQ(std::unique(slots.begin(), slots.end()), slots.end());
  EXPECT_EQ(slots.front(), 0);
  EXPECT_EQ(slots.back(), static_cast<int>(ex.csc().size()) - 1);

  ex.fill(sorted, 0.0);
  ex.fill(shuffled, 0.0);
  ASSERT_TRUE(sorted.factorize());
  ASSERT_TRUE(shuffled.factorize());
  EXPECT_EQ(sorted.negative_pivots(), ex.m);  // positive block, m constraint rows
  std::vector<double> b(static_cast<std::size_t>(ex.size()));
  for (int i = 0; i < ex.size(); ++i) b[static_cast<std::size_t>(i)] = std::sin(1.0 + i);
  const std::vector<double> zero(b.size(), 0.0);
  std::vector<double> x1, x2;
  sorted.solve(b, x1, zero, 1);
  shuffled.solve(b, x2, zero, 1);
  EXPECT_EQ(x1, x2);
  EXPECT_LT(max_abs(residual(sorted, x1, b)), 1e-12);
}

TEST(KktSystem, ATwinHasValuesAndAFactorisationOfItsOwn) {
  const Example ex;
  KktSystem K(ex.size(), ex.csc());
  ex.fill(K, 0.0);
  ASSERT_TRUE(K.factorize());
  std::vector<double> b(static_cast<std::size_t>(ex.size()));
  for (int i = 0; i < ex.size(); ++i) b[static_cast<std::size_t>(i)] = std::cos(0.5 + i);
  const std::vector<double> zero(b.size(), 0.0);
  std::vector<double> x_before;
  K.solve(b, x_before, zero, 1);

  KktSystem twin(K, KktSystem::SamePattern{});
  for (const auto& [r, c] : ex.csc()) EXPECT_EQ(twin.slot(r, c), K.slot(r, c));
  // Its values start at zero; copied from the original they are the same system.
  twin.copy_values_from(K);
  ASSERT_TRUE(twin.factorize());
  std::vector<double> x_twin;
  twin.solve(b, x_twin, zero, 1);
  EXPECT_EQ(x_twin, x_before);
  // Changed and refactorised, the twin solves its own system; the original is untouched.
  ex.fill(twin, 2.0);
  ASSERT_TRUE(twin.factorize());
  EXPECT_EQ(twin.negative_pivots(), ex.m);
  twin.solve(b, x_twin, zero, 1);
  EXPECT_LT(max_abs(residual(twin, x_twin, b)), 1e-12);
  EXPECT_GT(max_abs(residual(K, x_twin, b)), 1e-3);
  std::vector<double> x_after;
  K.solve(b, x_after, zero, 1);
  EXPECT_EQ(x_after, x_before);
  EXPECT_EQ(K.values()[K.slot(0, 0)], ex.value(0, 0, 0.0));
  EXPECT_THROW(KktSystem(twin, KktSystem::SamePattern{}), std::logic_error);
}
