// The cross-entropy sampler of Adaptive CBF-RRT* (the paper's §VI, Algorithm 2)
// in the core. Its specification is the numpy reference, ported step for step:
//   cbf_ompl/planning/density.py                 the WGKDE, the discretisation, the weights
//   cbf_ompl/planning/kl.py                      the two divergences and when they are taken
//   cbf_ompl/planning/cross_entropy_estimator.py the set G, the elite set, the three modes
// Fed the same goal trajectories, both fit the same estimate (points, weights,
// bandwidths; tests/test_native_cross_entropy.py compares them) and draw from
// the same law. Two differences, both in the random stream only: every draw
// comes from this object's own Rng (plan/rng.hpp, seeded from OMPL's RNG by
// the shell), and the diagnostic divergence that freeze=false skips makes no
// draws (the numpy estimator draws and discards them to keep its stream).
//
// One sample at a time: Planner<R>::sample() asks for each non-goal sample, so
// no batch can outlive a change of the law (the numpy path queues batches and
// drops them when G changes).
#pragma once
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "plan/rng.hpp"
#include "steer/linalg.hpp"

namespace cbf {

// Algorithm 2's readings (cross_entropy_estimator.MODES).
enum class CeMode : int { PERSISTENT = 0, LITERAL = 1, PAPER = 2 };
// The divergence between successive estimates (kl.KL_METHODS).
enum class KlMethod : int { MONTE_CARLO = 0, GRID = 1 };

// The estimator's parameters (CrossEntropyEstimator's; the shell validates them there first).
struct CrossEntropyOptions {
  std::vector<double> low, high;      // state bounds, one entry per component (angles: -pi, pi)
  std::vector<int> angle_indices;     // components wrapped into [-pi, pi)
  int position_dim = 2;               // leading components of the reference point
  double rho = 0.1;                   // elite quantile
  long points_per_trajectory = 20;    // e, configurations per elite trajectory
  std::vector<double> bandwidth;      // kernel sigma, one per component
  long n_v = 5;                       // re-estimate after this many new goal trajectories
  double kl_threshold = 0.1;          // freeze below this divergence
  long kl_samples = 500;              // M, Monte-Carlo draws of the divergence
  double density_probability = 0.5;   // share of density draws (persistent, paper)
  CeMode mode = CeMode::PERSISTENT;
  bool freeze = true;                 // whether the divergence may freeze the estimate
  KlMethod kl_method = KlMethod::MONTE_CARLO;
  long kl_grid = 40;                  // grid points per axis of the grid divergence
  long max_tries = 20;                // redraw rounds for draws outside the bounds
  long history_arrays = 10;           // estimates whose points and weights the history keeps
};

// np.mod(a + pi, 2 pi) - pi: into [-pi, pi), numpy's sign convention.
inline double ce_wrap(double a) {
  const double two_pi = 2.0 * kPi;
  double r = std::fmod(a + kPi, two_pi);
  if (r < 0.0) r += two_pi;
  return r - kPi;
}

// ce_wrap of an angle difference: the same value to an ulp without fmod for
// |a| < 3 pi (a difference of two wrapped angles), which log_density takes
// per kernel and query.
inline double ce_wrap_diff(double a) {
  if (a >= -kPi && a < kPi) return a;
  if (a >= kPi && a < 3.0 * kPi) return a - 2.0 * kPi;
  if (a < -kPi && a >= -3.0 * kPi) return a + 2.0 * kPi;
  return ce_wrap(a);
}

// exp(x) below this adds less than 1e-21 to a log-sum-exp sum >= 1 (the
// largest term is exp(0)): skipped, the sum is the same to rounding.
constexpr double CE_LSE_CUTOFF = -50.0;

// Standard normal draws from an Rng by Box-Muller, written out (not
// std::normal_distribution, whose algorithm is implementation-defined).
class NormalDraws {
 public:
  double operator()(Rng& rng) {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - rng.uniform();  // (0, 1]: log stays finite
    const double u2 = rng.uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * kPi * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * kPi * u2);
  }

 private:
  double spare_ = 0.0;
  bool has_spare_ = false;
};

// density.discretize_trajectory: e configurations evenly spaced along the
// position arc length of (L, n) states, linearly interpolated (angles along the
// shorter arc); zero length is spaced by state index. Writes (e, n) into out.
inline void ce_discretize(const double* q, long L, int n, long e, const std::vector<int>& ang, int pdim,
                          std::vector<double>& out) {
  out.assign(static_cast<std::size_t>(e) * n, 0.0);
  if (L == 1) {
    for (long r = 0; r < e; ++r) std::copy(q, q + n, out.begin() + r * n);
    return;
  }
  std::vector<double> s(static_cast<std::size_t>(L), 0.0);
  for (long k = 0; k + 1 < L; ++k) {
    double d2 = 0.0;
    for (int j = 0; j < pdim; ++j) {
      const double d = q[(k + 1) * n + j] - q[k * n + j];
      d2 += d * d;
    }
    s[k + 1] = s[k] + std::sqrt(d2);
  }
  if (!(s[L - 1] > 0.0))
    for (long k = 0; k < L; ++k) s[k] = static_cast<double>(k);
  const double total = s[L - 1];
  const double step = e > 1 ? total / static_cast<double>(e - 1) : 0.0;
  for (long r = 0; r < e; ++r) {
    // np.linspace(0, total, e): i * step, the last one exactly total.
    const double target = e == 1 ? 0.5 * total : (r == e - 1 ? total : static_cast<double>(r) * step);
    long k = static_cast<long>(std::upper_bound(s.begin(), s.end(), target) - s.begin()) - 1;
    k = std::clamp(k, 0L, L - 2);
    const double span = s[k + 1] - s[k];
    const double t = span > 0.0 ? (target - s[k]) / span : 0.0;
    double* o = out.data() + r * n;
    for (int j = 0; j < n; ++j) o[j] = q[k * n + j] + t * (q[(k + 1) * n + j] - q[k * n + j]);
    for (const int a : ang) o[a] = ce_wrap(q[k * n + a] + t * ce_wrap(q[(k + 1) * n + a] - q[k * n + a]));
  }
}

// density.kde_weights: w_i = 1 - J_i / sum J, normalised; one point gets 1, all-zero costs equal weights.
inline std::vector<double> ce_kde_weights(const std::vector<double>& c) {
  if (c.empty()) throw std::invalid_argument("costs: need at least one elite configuration");
  if (c.size() == 1) return {1.0};
  double total = 0.0;
  for (const double x : c) total += x;
  std::vector<double> w(c.size(), 1.0 / static_cast<double>(c.size()));
  if (total <= 0.0) return w;
  double sum = 0.0;
  for (std::size_t i = 0; i < c.size(); ++i) {
    w[i] = 1.0 - c[i] / total;
    sum += w[i];
  }
  for (double& x : w) x /= sum;
  return w;
}

// cross_entropy_estimator.elite_indices: ascending indices of the costs at or
// below gamma, numpy's inverted-CDF rho-quantile (an observed cost, so never
// empty); the index arithmetic is numpy's, rounding included.
inline std::vector<long> ce_elite_indices(const std::vector<double>& c, double rho) {
  if (c.empty()) throw std::invalid_argument("costs: need at least one trajectory");
  const double index = static_cast<double>(c.size()) * rho - 1.0;
  const double previous = std::floor(index);
  double pos = index - previous == 0.0 ? previous : previous + 1.0;
  pos = std::clamp(pos, 0.0, static_cast<double>(c.size() - 1));
  // The order statistic alone (O(|G|) per re-estimate, not a sort).
  std::vector<double> sorted(c);
  const auto at = sorted.begin() + static_cast<std::ptrdiff_t>(pos);
  std::nth_element(sorted.begin(), at, sorted.end());
  const double gamma = *at;
  std::vector<long> out;
  for (std::size_t i = 0; i < c.size(); ++i)
    if (c[i] <= gamma) out.push_back(static_cast<long>(i));
  return out;
}

// One weighted Gaussian KDE (density.CrossEntropyDensity): m kernels with
// normalised weights and a per-component bandwidth, angle differences wrapped.
class Kde {
 public:
  Kde(std::vector<double> points, std::vector<double> weights, std::vector<double> bandwidth,
      std::vector<int> angle_indices)
      : points_(std::move(points)), weights_(std::move(weights)), bw_(std::move(bandwidth)),
        is_angle_(bw_.size(), 0) {
    const std::size_t n = bw_.size();
    if (n == 0 || points_.size() != weights_.size() * n || weights_.empty())
      throw std::invalid_argument("points must have shape (m, n) with m = len(weights) >= 1, n = len(bandwidth)");
    double sum = 0.0;
    for (const double w : weights_) {
      if (!(w >= 0.0)) throw std::invalid_argument("weights must be non-negative");
      sum += w;
    }
    if (std::fabs(sum - 1.0) > 1e-9) throw std::invalid_argument("weights must sum to 1");
    for (const double b : bw_)
      if (!(b > 0.0) || !std::isfinite(b)) throw std::invalid_argument("bandwidth must be positive and finite");
    for (const int a : angle_indices) {
      if (a < 0 || static_cast<std::size_t>(a) >= n) throw std::invalid_argument("angle index out of range");
      is_angle_[a] = 1;
    }
    log_w_.resize(weights_.size());
    cdf_.resize(weights_.size());
    double acc = 0.0;
    for (std::size_t i = 0; i < weights_.size(); ++i) {
      // Kernels of one trajectory share its weight: one log per run of equal weights.
      log_w_[i] = i > 0 && weights_[i] == weights_[i - 1]
                      ? log_w_[i - 1]
                      : std::log(std::max(weights_[i], std::numeric_limits<double>::min()));
      acc += weights_[i];
      cdf_[i] = acc;
    }
    for (double& x : cdf_) x /= acc;
    inv_bw_.resize(n);
    for (std::size_t d = 0; d < n; ++d) inv_bw_[d] = 1.0 / bw_[d];
    scratch_.resize(weights_.size());
  }

  int dim() const { return static_cast<int>(bw_.size()); }
  std::size_t size() const { return weights_.size(); }
  const std::vector<double>& points() const { return points_; }
  const std::vector<double>& weights() const { return weights_; }
  const std::vector<double>& bandwidth() const { return bw_; }

  // log g(x) over the first `dims` components (all by default: the density;
  // fewer: the marginal of the leading components, a product kernel's
  // marginal per kernel), by log-sum-exp over the kernels.
  double log_density(const double* x, int dims = -1) const {
    const int n = dim();
    const int k = dims < 0 ? n : dims;
    double log_norm = 0.0;
    for (int d = 0; d < k; ++d) log_norm += std::log(std::sqrt(2.0 * kPi) * bw_[d]);
    double amax = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < size(); ++i) {
      const double* p = points_.data() + i * n;
      double q = 0.0;
      for (int d = 0; d < k; ++d) {
        double diff = x[d] - p[d];
        if (is_angle_[d]) diff = ce_wrap_diff(diff);
        diff *= inv_bw_[d];
        q += diff * diff;
      }
      scratch_[i] = log_w_[i] - 0.5 * q;
      amax = std::max(amax, scratch_[i]);
    }
    double sum = 0.0;
    for (std::size_t i = 0; i < size(); ++i) {
      const double t = scratch_[i] - amax;
      if (t > CE_LSE_CUTOFF) sum += std::exp(t);
    }
    return amax + std::log(sum) - log_norm;
  }

  // One draw of the untruncated mixture: a kernel by its weight (numpy's
  // choice: the normalised cumulative weights, side="right"), plus N(0, diag sigma^2), angles wrapped.
  void draw(Rng& rng, NormalDraws& normal, double* out) const {
    const double u = rng.uniform();
    std::size_t i = static_cast<std::size_t>(std::upper_bound(cdf_.begin(), cdf_.end(), u) - cdf_.begin());
    i = std::min(i, size() - 1);
    const int n = dim();
    const double* p = points_.data() + i * n;
    for (int d = 0; d < n; ++d) out[d] = p[d] + normal(rng) * bw_[d];
    for (int d = 0; d < n; ++d)
      if (is_angle_[d]) out[d] = ce_wrap(out[d]);
  }

  // Monte-Carlo D_KL(this || old) with `samples` draws from this (kl_from).
  double kl_from(const Kde& old, Rng& rng, NormalDraws& normal, long samples) const {
    std::vector<double> x(static_cast<std::size_t>(dim()));
    double sum = 0.0;
    for (long s = 0; s < samples; ++s) {
      draw(rng, normal, x.data());
      sum += log_density(x.data()) - old.log_density(x.data());
    }
    return sum / static_cast<double>(samples);
  }

 private:
  std::vector<double> points_, weights_, bw_, log_w_, cdf_, inv_bw_;
  std::vector<char> is_angle_;
  mutable std::vector<double> scratch_;  // per-kernel exponents of log_density
};

// kl.grid_kl: the authors' divergence of the position marginals,
// sum_k g_old(x_k) log2(g_old(x_k) / g_new(x_k)) over the n^D grid spanning
// low..high on the first D = position_dim components (unnormalised values).
inline double ce_grid_kl(const Kde& old, const Kde& fresh, const std::vector<double>& low,
                         const std::vector<double>& high, long n, int pdim) {
  std::vector<std::vector<double>> axes(static_cast<std::size_t>(pdim));
  for (int d = 0; d < pdim; ++d) {
    axes[d].resize(static_cast<std::size_t>(n));
    const double step = (high[d] - low[d]) / static_cast<double>(n - 1);
    for (long i = 0; i < n; ++i) axes[d][i] = i == n - 1 ? high[d] : low[d] + static_cast<double>(i) * step;
  }
  std::vector<long> idx(static_cast<std::size_t>(pdim), 0);
  std::vector<double> x(static_cast<std::size_t>(old.dim()), 0.0);
  double sum = 0.0;
  long total = 1;
  for (int d = 0; d < pdim; ++d) total *= n;
  for (long k = 0; k < total; ++k) {
    for (int d = 0; d < pdim; ++d) x[d] = axes[d][idx[d]];
    const double lo = old.log_density(x.data(), pdim);
    const double ln = fresh.log_density(x.data(), pdim);
    sum += std::exp(lo) * (lo - ln);
    for (int d = 0; d < pdim && ++idx[d] == n; ++d) idx[d] = 0;
  }
  return sum / std::log(2.0);
}

// One estimate's record (cross_entropy_estimator.Adaptation).
struct CeAdaptation {
  std::vector<double> points, weights;  // (m, n) and (m,), empty past history_arrays
  std::optional<double> kl;             // none for the first estimate and skipped diagnostics
  long num_goal_trajectories = 0;
  double gamma = 0.0;
  long num_elite = 0;
};

// The set G of goal trajectories, its adaptive density, and Algorithm 2's
// sampling rule (CrossEntropyEstimator, without the validity callback: the
// planner's own sampler has none; a user's sampler stays on the numpy path).
class CrossEntropy {
 public:
  CrossEntropy(CrossEntropyOptions options, std::uint64_t seed) : o_(std::move(options)), rng_(seed) {
    const std::size_t n = o_.low.size();
    if (n == 0 || o_.high.size() != n || o_.bandwidth.size() != n)
      throw std::invalid_argument("low, high and bandwidth need one entry per state component");
    for (std::size_t i = 0; i < n; ++i)
      if (!(o_.low[i] < o_.high[i])) throw std::invalid_argument("bounds: need low < high in every dimension");
    for (const int a : o_.angle_indices)
      if (a < 0 || static_cast<std::size_t>(a) >= n) throw std::invalid_argument("angle index out of range");
    if (o_.position_dim < 1 || static_cast<std::size_t>(o_.position_dim) > n)
      throw std::invalid_argument("position_dim must lie in [1, state dimension]");
    if (!(o_.rho > 0.0 && o_.rho <= 1.0)) throw std::invalid_argument("rho must lie in (0, 1]");
    if (o_.points_per_trajectory < 1 || o_.n_v < 1 || o_.kl_samples < 1 || o_.max_tries < 1 || o_.kl_grid < 2 ||
        o_.history_arrays < 0)
      throw std::invalid_argument("points_per_trajectory, n_v, kl_samples, max_tries >= 1, kl_grid >= 2");
    if (!(o_.density_probability >= 0.0 && o_.density_probability <= 1.0))
      throw std::invalid_argument("density_probability must lie in [0, 1]");
    if (!(o_.kl_threshold > 0.0)) throw std::invalid_argument("kl_threshold must be positive");
    for (const double b : o_.bandwidth)
      if (!(b > 0.0) || !std::isfinite(b)) throw std::invalid_argument("bandwidth must be positive and finite");
  }

  int dim() const { return static_cast<int>(o_.low.size()); }
  const CrossEntropyOptions& options() const { return o_; }

  // Adds a goal trajectory (L, n) with cost >= 0; true if it re-estimated (add).
  bool add(const double* states, long L, double cost) {
    if (L < 1) throw std::invalid_argument("states: need L >= 1 rows");
    if (!(cost >= 0.0) || !std::isfinite(cost)) throw std::invalid_argument("cost must be finite and non-negative");
    for (long i = 0; i < L * dim(); ++i)
      if (!std::isfinite(states[i])) throw std::invalid_argument("states must be finite");
    trajectories_.emplace_back();
    ce_discretize(states, L, dim(), o_.points_per_trajectory, o_.angle_indices, o_.position_dim,
                  trajectories_.back());
    costs_.push_back(cost);
    if (converged_) return false;  // frozen: counted, the estimate stays
    if (size() - estimated_at_ < o_.n_v) return false;
    if (o_.mode == CeMode::PERSISTENT) {
      reestimate();
      return true;
    }
    // Literal: Algorithm 2 estimates on the next Sample call; paper: inside Sample.
    if (o_.mode == CeMode::LITERAL) pending_ = size() % o_.n_v == 0 || pending_;
    return false;
  }

  // One sample following the mode into out (n values); true if it is a density draw (sample(1)).
  bool sample(double* out) {
    bool use = false;
    switch (o_.mode) {
      case CeMode::LITERAL:
        if (converged_) {
          use = true;
        } else if (pending_) {
          reestimate();
          use = true;  // only the call that re-estimated samples the density
        }
        break;
      case CeMode::PAPER:
        use = paper_choice();
        break;
      case CeMode::PERSISTENT:
        use = estimate_.has_value() && rng_.uniform() < o_.density_probability;
        break;
    }
    if (use) {
      from_density(out);
      ++density_draws_;
    } else {
      uniform(out);
      ++uniform_draws_;
    }
    return use;
  }

  // log g(x) of the current estimate (it must exist).
  double log_density(const double* x) const {
    if (!estimate_) throw std::logic_error("no estimate yet");
    return estimate_->log_density(x);
  }

  long size() const { return static_cast<long>(costs_.size()); }  // |G|
  const std::optional<Kde>& estimate() const { return estimate_; }
  const std::vector<CeAdaptation>& history() const { return history_; }
  long adaptations() const { return static_cast<long>(history_.size()); }
  bool converged() const { return converged_; }
  const std::optional<double>& last_kl() const { return last_kl_; }
  long density_draws() const { return density_draws_; }
  long uniform_draws() const { return uniform_draws_; }

 private:
  CrossEntropyOptions o_;
  Rng rng_;
  NormalDraws normal_;
  std::vector<std::vector<double>> trajectories_;  // discretised, (e, n) each
  std::vector<double> costs_;
  std::optional<Kde> estimate_;
  std::vector<CeAdaptation> history_;
  std::optional<double> last_kl_;
  bool converged_ = false, pending_ = false;
  long estimated_at_ = 0;  // |G| at the last estimate
  long density_draws_ = 0, uniform_draws_ = 0;

  bool in_bounds(const double* x) const {
    for (int d = 0; d < dim(); ++d)
      if (!(x[d] >= o_.low[d] && x[d] <= o_.high[d])) return false;
    return true;
  }
  void uniform(double* out) {
    for (int d = 0; d < dim(); ++d) out[d] = rng_.uniform(o_.low[d], o_.high[d]);
  }
  // A draw of the estimate truncated to the bounds: redrawn up to max_tries
  // rounds, then clipped (and angles wrapped), as _screened does.
  void from_density(double* out) {
    for (long t = 0; t < o_.max_tries; ++t) {
      estimate_->draw(rng_, normal_, out);
      if (in_bounds(out)) return;
    }
    for (int d = 0; d < dim(); ++d) out[d] = std::clamp(out[d], o_.low[d], o_.high[d]);
    for (const int a : o_.angle_indices) out[a] = ce_wrap(out[a]);
  }

  // Algorithm 2 as printed (_paper_choice): a density draw when u <= p and G is
  // not empty, and then the estimate is frozen or |G| mod n_v = 0 (re-estimated
  // first unless G has not changed since the last estimate).
  bool paper_choice() {
    const bool gate = rng_.uniform() <= o_.density_probability;
    if (size() == 0 || !gate) return false;
    if (converged_) return true;
    if (size() % o_.n_v != 0) return false;
    if (size() != estimated_at_) reestimate();
    return true;
  }

  // kl.divergence: the grid divergence always; the Monte-Carlo one with the
  // freeze, and without it (a diagnostic) at estimates 2, 3, 5, 9, 17, ... only.
  std::optional<double> divergence(const Kde& old, const Kde& fresh, long estimates_made) {
    if (o_.kl_method == KlMethod::GRID) return ce_grid_kl(old, fresh, o_.low, o_.high, o_.kl_grid, o_.position_dim);
    const long j = estimates_made;
    if (o_.freeze || (j & (j - 1)) == 0) return fresh.kl_from(old, rng_, normal_, o_.kl_samples);
    return std::nullopt;
  }

  void reestimate() {
    const std::vector<long> elite = ce_elite_indices(costs_, o_.rho);
    const long e = o_.points_per_trajectory;
    std::vector<double> points, point_costs;
    points.reserve(elite.size() * static_cast<std::size_t>(e * dim()));
    point_costs.reserve(elite.size() * static_cast<std::size_t>(e));
    double gamma = -std::numeric_limits<double>::infinity();
    for (const long i : elite) {
      points.insert(points.end(), trajectories_[i].begin(), trajectories_[i].end());
      point_costs.insert(point_costs.end(), static_cast<std::size_t>(e), costs_[i]);
      gamma = std::max(gamma, costs_[i]);
    }
    Kde fresh(std::move(points), ce_kde_weights(point_costs), o_.bandwidth, o_.angle_indices);
    std::optional<double> kl;
    if (estimate_) kl = divergence(*estimate_, fresh, adaptations());
    CeAdaptation record;
    if (adaptations() < o_.history_arrays) {
      record.points = fresh.points();
      record.weights = fresh.weights();
    }
    record.kl = kl;
    record.num_goal_trajectories = size();
    record.gamma = gamma;
    record.num_elite = static_cast<long>(elite.size());
    estimate_.emplace(std::move(fresh));
    if (kl) last_kl_ = kl;
    estimated_at_ = size();
    pending_ = false;
    history_.push_back(std::move(record));
    if (o_.freeze && kl && *kl < o_.kl_threshold) converged_ = true;
  }
};

}  // namespace cbf
