// Invariants of the distance-barrier headers (Box<2>, Box<3>, Cylinder<3>) over
// random and degenerate segments (zero length, on the axis / centre lines):
// segment_min <= both end values, tube bound <= segment_min, hvv >= 0, all
// finite. Compiled by tests/test_shape_cylinder.py with the core's flags; also
// clean with -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=undefined.
#include <cmath>
#include <cstdio>
#include <random>

#include "shapes/box.hpp"
#include "shapes/cylinder.hpp"

using namespace cbf;

template <class S, int D>
long run(std::mt19937_64& gen, const double* row, long n) {
  S s = S::from_row(row);
  s.prepare_cull(1.0, 2.0, 0.1);
  std::uniform_real_distribution<double> u(-4.0, 4.0);
  long bad = 0;
  for (long t = 0; t < n; ++t) {
    Vec<D> a{}, b{};
    for (int i = 0; i < D; ++i) {
      a[i] = u(gen);
      b[i] = (t % 7 == 0) ? a[i] : u(gen);
    }
    if (t % 11 == 0)
      for (int i = 0; i + 1 < D; ++i) a[i] = s.c[i];
    const double h0 = s.value(a), h1 = s.value(b);
    const Vec<D> g = s.gradient(a);
    const double m = s.segment_min(a, b, h0, h1);
    const double tb = s.tube_lower_bound(a, b, h0, h1, g, norm<D>(sub<D>(b, a)), 0.01);
    const double hv = s.hvv(a, sub<D>(b, a));
    Vec<D> lo{}, hi{};
    const bool boxed = s.cull_box(lo, hi);
    const bool ok = m <= h0 && m <= h1 && tb <= m && hv >= 0.0 && boxed &&
                    std::isfinite(m + tb + hv + norm<D>(g) + lo[0] + hi[0]);
    bad += ok ? 0 : 1;
    (void)s.may_matter(a, 1.0, 1.0, 2.0, 0.1);
  }
  return bad;
}

int main() {
  std::mt19937_64 gen(1);
  const double c = 0.5, s = 0.8660254037844386;
  const double box2[] = {0.3, -0.2, 1.0, 0.5, c, -s, s, c, 0.3};
  const double box3[] = {0, 0, 0, 1.0, 0.5, 0.25, c, -s, 0, s, c, 0, 0, 0, 1, 0.3};
  const double cyl3[] = {0, 0, 0, 1, 0, 0, 0, c, -s, 0, s, c, 0.7, 1.0, 0.3};
  const long n = 200000;
  const long bad = run<Box<2>, 2>(gen, box2, n) + run<Box<3>, 3>(gen, box3, n) + run<Cylinder<3>, 3>(gen, cyl3, n);
  std::printf("%s %ld\n", bad ? "bad" : "ok", bad ? bad : 3 * n);
  return bad != 0;
}
