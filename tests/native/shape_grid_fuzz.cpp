// Randomised check of the culling grid (steer/shape_grid.hpp) in 2-D and 3-D:
// over random scenes of ellipses / ellipsoids (sizes over four decades, random
// orientations, a dense cluster, a few never-culled ones) and half-planes, the
// kept set of Scene::cull through the grid equals the linear scan's, element
// for element in the same order, for random query points and reaches
// (0, tiny, huge, inf, NaN, negative). tests/test_shape_grid_native.py builds
// and runs it; by hand:
//
//   g++ -std=c++17 -O1 -g -fsanitize=address,undefined -Icbf_ompl/native/src tests/native/shape_grid_fuzz.cpp -o /tmp/shape_grid_fuzz
//   /tmp/shape_grid_fuzz
//
// prints "ok <queries>" and exits 0, or names the first mismatch and exits 1.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <random>
#include <vector>

#include "shapes/registry.hpp"

using namespace cbf;

namespace {

template <int D>
Ellipse<D> random_ellipse(std::mt19937_64& rng, const Vec<D>& c, double scale) {
  std::normal_distribution<double> N(0.0, 1.0);
  std::uniform_real_distribution<double> U(-2.0, 1.5);
  // A random orthonormal basis (Gram-Schmidt) and semi-axes 10^U times scale.
  double Q[D][D];
  for (int k = 0; k < D; ++k) {
    for (;;) {
      for (int i = 0; i < D; ++i) Q[k][i] = N(rng);
      for (int j = 0; j < k; ++j) {
        double d = 0.0;
        for (int i = 0; i < D; ++i) d += Q[k][i] * Q[j][i];
        for (int i = 0; i < D; ++i) Q[k][i] -= d * Q[j][i];
      }
      double n = 0.0;
      for (int i = 0; i < D; ++i) n += Q[k][i] * Q[k][i];
      if (n > 1e-6) {
        for (int i = 0; i < D; ++i) Q[k][i] /= std::sqrt(n);
        break;
      }
    }
  }
  Ellipse<D> e;
  e.c = c;
  double lmin = std::numeric_limits<double>::infinity(), lmax = 0.0;
  double lam[D];
  for (int k = 0; k < D; ++k) {
    const double a = scale * std::pow(10.0, U(rng));
    lam[k] = 1.0 / (a * a);
    lmin = std::fmin(lmin, lam[k]);
    lmax = std::fmax(lmax, lam[k]);
  }
  for (int i = 0; i < D; ++i)
    for (int j = 0; j < D; ++j) {
      double s = 0.0;
      for (int k = 0; k < D; ++k) s += Q[k][i] * lam[k] * Q[k][j];
      e.E[i][j] = s;
    }
  e.lambda_min = lmin;
  e.lambda_max = lmax;
  return e;
}

template <int D>
long fuzz(int trials) {
  const double inf = std::numeric_limits<double>::infinity();
  const double reaches[] = {0.0, 1e-12, 0.05, 0.5, 2.0, 7.0, 30.0, 1e3, 1e300, inf, -1.0, std::nan("")};
  long queries = 0;
  for (int trial = 0; trial < trials; ++trial) {
    std::mt19937_64 rng(1000 * D + trial);
    std::uniform_real_distribution<double> P(-50.0, 50.0), Q(-80.0, 80.0), Unit(0.0, 1.0);
    std::normal_distribution<double> N(0.0, 1.0);
    BuiltinScene<D> scene;
    auto& ell = scene.template shapes<Ellipse<D>>();
    const int n = 1 + static_cast<int>(Unit(rng) * 600);
    for (int k = 0; k < n; ++k) {
      Vec<D> c{};
      for (int i = 0; i < D; ++i) c[i] = P(rng);
      ell.push_back(random_ellipse<D>(rng, c, k < n / 50 + 1 ? 30.0 : 1.0));
    }
    for (int k = 0; k < n / 4; ++k) {  // a cluster of small equal ones
      Vec<D> c{};
      for (int i = 0; i < D; ++i) c[i] = 10.0 + 0.5 * N(rng);
      ell.push_back(random_ellipse<D>(rng, c, 0.3));
    }
    if (trial % 3 == 0) ell[ell.size() / 2].lambda_min = 0.0;  // never culled: always checked
    if (trial % 10 == 7) {  // centres near the largest doubles: a level whose span overflows
      Vec<D> far{}, near{};
      far.fill(1.7e308);
      near.fill(-1.7e308);
      ell.push_back(random_ellipse<D>(rng, far, 1.0));
      ell.push_back(random_ellipse<D>(rng, near, 1.0));
    }
    auto& planes = scene.template shapes<HalfPlane<D>>();
    for (int k = 0; k < 6; ++k) {
      HalfPlane<D> h;
      double s = 0.0;
      for (int i = 0; i < D; ++i) {
        h.n[i] = N(rng);
        s += h.n[i] * h.n[i];
      }
      h.n_norm = std::sqrt(s);
      h.b = 20.0 + 60.0 * Unit(rng);
      planes.push_back(h);
    }
    const double c_h = 0.1 + 2.0 * Unit(rng), c_g = 0.1 + 20.0 * Unit(rng), margin = 0.3 * Unit(rng);
    scene.prepare_cull(c_h, c_g, margin);
    for (int q = 0; q < 60; ++q) {
      Vec<D> p{};
      if (q % 6 == 5) {
        p = ell[static_cast<size_t>(Unit(rng) * n) % ell.size()].c;
      } else {
        for (int i = 0; i < D; ++i) p[i] = Q(rng);
      }
      if (q == 59) p[0] = 1e6;
      for (double r : reaches) {
        for (const double reach : {r, -5.0 * std::log(Unit(rng) + 1e-300)}) {
          scene.cull(p, reach, true, c_h, c_g, margin, false);
          const std::vector<int> ge = std::get<0>(scene.slots).active, gp = std::get<1>(scene.slots).active;
          scene.cull(p, reach, true, c_h, c_g, margin, true);
          const std::vector<int>& be = std::get<0>(scene.slots).active;
          const std::vector<int>& bp = std::get<1>(scene.slots).active;
          ++queries;
          if (ge != be || gp != bp) {
            std::printf("mismatch: D=%d trial=%d query=%d reach=%g kept grid %zu / scan %zu\n", D, trial, q, reach,
                        ge.size(), be.size());
            std::exit(1);
          }
        }
      }
    }
  }
  return queries;
}

}  // namespace

int main() {
  const long q = fuzz<2>(40) + fuzz<3>(40);
  std::printf("ok %ld\n", q);
  return 0;
}
