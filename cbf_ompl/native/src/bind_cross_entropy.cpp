// Bindings of the core's cross-entropy sampler (plan/cross_entropy.hpp):
// CrossEntropyOptions field by field, the CrossEntropy estimator (the set G,
// the estimate, the record), and test hooks of its building blocks in
// `_testing` (the numpy reference's tests compare them). Plain values in and out.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <stdexcept>
#include <vector>

#include "plan/cross_entropy.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using In1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<nb::numpy, double>;

Out array(std::vector<double> values, std::size_t rows, std::size_t cols) {
  auto* data = new std::vector<double>(std::move(values));
  nb::capsule owner(data, [](void* p) noexcept { delete static_cast<std::vector<double>*>(p); });
  if (cols == 0) return Out(data->data(), {rows}, owner);
  return Out(data->data(), {rows, cols}, owner);
}

Out points_array(const std::vector<double>& points, int n) {
  return array(points, points.size() / static_cast<std::size_t>(n), static_cast<std::size_t>(n));
}

void check_cols(const In2& x, int n, const char* what) {
  if (x.shape(1) != static_cast<std::size_t>(n))
    throw std::invalid_argument(std::string(what) + " must have shape (k, " + std::to_string(n) + ")");
}

// Evaluates f(row) for every row of x.
template <class F>
Out per_row(const In2& x, F&& f) {
  std::vector<double> out(x.shape(0));
  for (std::size_t i = 0; i < x.shape(0); ++i) out[i] = f(x.data() + i * x.shape(1));
  return array(std::move(out), x.shape(0), 0);
}

cbf::Kde make_kde(const In2& points, const In1& weights, const In1& bandwidth, const std::vector<int>& angles) {
  return cbf::Kde(std::vector<double>(points.data(), points.data() + points.size()),
                  std::vector<double>(weights.data(), weights.data() + weights.size()),
                  std::vector<double>(bandwidth.data(), bandwidth.data() + bandwidth.size()), angles);
}

void bind_testing(nb::module_& t) {
  t.def(
      "ce_discretize",
      [](const In2& states, long e, const std::vector<int>& angles, int position_dim) {
        std::vector<double> out;
        const int n = static_cast<int>(states.shape(1));
        cbf::ce_discretize(states.data(), static_cast<long>(states.shape(0)), n, e, angles, position_dim, out);
        return points_array(out, n);
      },
      "states"_a, "e"_a, "angle_indices"_a, "position_dim"_a, "density.discretize_trajectory in the core.");
  t.def(
      "ce_kde_weights", [](const std::vector<double>& costs) { return cbf::ce_kde_weights(costs); }, "costs"_a,
      "density.kde_weights in the core.");
  t.def(
      "ce_elite_indices", [](const std::vector<double>& costs, double rho) { return cbf::ce_elite_indices(costs, rho); },
      "costs"_a, "rho"_a, "cross_entropy_estimator.elite_indices in the core.");
  nb::class_<cbf::Kde>(t, "Kde", "One weighted Gaussian KDE of the core (density.CrossEntropyDensity).")
      .def(
          "__init__",
          [](cbf::Kde* self, const In2& p, const In1& w, const In1& b, const std::vector<int>& a) {
            new (self) cbf::Kde(make_kde(p, w, b, a));
          },
          "points"_a, "weights"_a, "bandwidth"_a, "angle_indices"_a)
      .def(
          "log_density",
          [](const cbf::Kde& k, const In2& x, int dims) {
            check_cols(x, dims < 0 ? k.dim() : dims, "points");
            return per_row(x, [&](const double* r) { return k.log_density(r, dims); });
          },
          "points"_a, "dims"_a = -1)
      .def(
          "draw",
          [](const cbf::Kde& k, long n, std::uint64_t seed) {
            cbf::Rng rng(seed);
            cbf::NormalDraws normal;
            std::vector<double> out(static_cast<std::size_t>(n * k.dim()));
            for (long i = 0; i < n; ++i) k.draw(rng, normal, out.data() + i * k.dim());
            return points_array(out, k.dim());
          },
          "n"_a, "seed"_a, "n draws of the untruncated mixture from a fresh Rng(seed).")
      .def(
          "kl_from",
          [](const cbf::Kde& k, const cbf::Kde& old, long samples, std::uint64_t seed) {
            cbf::Rng rng(seed);
            cbf::NormalDraws normal;
            return k.kl_from(old, rng, normal, samples);
          },
          "old"_a, "samples"_a, "seed"_a, "Monte-Carlo KL(self || old) on the draws `draw(samples, seed)` gives.");
  t.def("ce_grid_kl", &cbf::ce_grid_kl, "old"_a, "new"_a, "low"_a, "high"_a, "n"_a, "position_dim"_a,
        "kl.grid_kl in the core.");
}

}  // namespace

void bind_cross_entropy(nb::module_& m, nb::module_& testing) {
  nb::enum_<cbf::CeMode>(m, "CrossEntropyMode", "Algorithm 2's readings (cross_entropy_estimator.MODES).")
      .value("persistent", cbf::CeMode::PERSISTENT)
      .value("literal", cbf::CeMode::LITERAL)
      .value("paper", cbf::CeMode::PAPER);
  nb::enum_<cbf::KlMethod>(m, "KlMethod", "The divergence between successive estimates (kl.KL_METHODS).")
      .value("monte_carlo", cbf::KlMethod::MONTE_CARLO)
      .value("grid", cbf::KlMethod::GRID);
  using O = cbf::CrossEntropyOptions;
  nb::class_<O>(m, "CrossEntropyOptions", "The core cross-entropy sampler's parameters (CrossEntropyEstimator's).")
      .def(nb::init<>())
      .def_rw("low", &O::low)
      .def_rw("high", &O::high)
      .def_rw("angle_indices", &O::angle_indices)
      .def_rw("position_dim", &O::position_dim)
      .def_rw("rho", &O::rho)
      .def_rw("points_per_trajectory", &O::points_per_trajectory)
      .def_rw("bandwidth", &O::bandwidth)
      .def_rw("n_v", &O::n_v)
      .def_rw("kl_threshold", &O::kl_threshold)
      .def_rw("kl_samples", &O::kl_samples)
      .def_rw("density_probability", &O::density_probability)
      .def_rw("mode", &O::mode)
      .def_rw("freeze", &O::freeze)
      .def_rw("kl_method", &O::kl_method)
      .def_rw("kl_grid", &O::kl_grid)
      .def_rw("max_tries", &O::max_tries)
      .def_rw("history_arrays", &O::history_arrays);
  using C = cbf::CrossEntropy;
  nb::class_<C>(m, "CrossEntropy", "The core's cross-entropy sampler: the set G, its estimate, Algorithm 2's draws.")
      .def(nb::init<O, std::uint64_t>(), "options"_a, "seed"_a)
      .def_prop_ro("dim", &C::dim)
      .def_prop_ro("options", &C::options)
      .def(
          "add",
          [](C& self, const In2& states, double cost) {
            check_cols(states, self.dim(), "states");
            return self.add(states.data(), static_cast<long>(states.shape(0)), cost);
          },
          "states"_a, "cost"_a, "Adds a goal trajectory (L, n); True if it re-estimated.")
      .def(
          "sample",
          [](C& self, long n) {
            std::vector<double> out(static_cast<std::size_t>(n * self.dim()));
            std::vector<double> flags(static_cast<std::size_t>(n));
            for (long i = 0; i < n; ++i) flags[i] = self.sample(out.data() + i * self.dim()) ? 1.0 : 0.0;
            return nb::make_tuple(points_array(out, self.dim()), array(std::move(flags), n, 0));
          },
          "n"_a, "n samples, one at a time as the planner draws them: ((n, dim) states, (n,) 1.0 for density draws).")
      .def(
          "log_density",
          [](const C& self, const In2& x) {
            check_cols(x, self.dim(), "points");
            return per_row(x, [&](const double* r) { return self.log_density(r); });
          },
          "points"_a)
      .def_prop_ro("num_goal_trajectories", &C::size)
      .def_prop_ro("adaptations", &C::adaptations)
      .def_prop_ro("converged", &C::converged)
      .def_prop_ro("last_kl", &C::last_kl)
      .def_prop_ro("has_estimate", [](const C& self) { return self.estimate().has_value(); })
      .def_prop_ro("density_draws", &C::density_draws)
      .def_prop_ro("uniform_draws", &C::uniform_draws)
      .def(
          "estimate",
          [](const C& self) {
            if (!self.estimate()) throw std::logic_error("no estimate yet");
            const cbf::Kde& k = *self.estimate();
            return nb::make_tuple(points_array(k.points(), k.dim()), array(k.weights(), k.size(), 0),
                                  array(k.bandwidth(), k.bandwidth().size(), 0));
          },
          "(points (m, n), weights (m,), bandwidth (n,)) of the current estimate.")
      .def(
          "history",
          [](const C& self) {
            nb::list out;
            for (const cbf::CeAdaptation& a : self.history())
              out.append(nb::make_tuple(points_array(a.points, self.dim()), array(a.weights, a.weights.size(), 0),
                                        a.kl, a.num_goal_trajectories, a.gamma, a.num_elite));
            return out;
          },
          "One (points, weights, kl or None, |G|, gamma, elite count) per estimate, oldest first.");
  bind_testing(testing);
}
