// Randomised check of the native tree under AddressSanitizer and UBSan
// (not part of pytest: compiling with sanitizers takes about a minute here).
// Random inserts (lattice points with ties and duplicates, or uniform),
// reparents (cycles refused) and queries, compared with brute force:
//
//   g++ -std=c++17 -O1 -g -fsanitize=address,undefined -fno-omit-frame-pointer \
//       -Icbf_ompl/native/src tests/native/tree_fuzz.cpp \
//       cbf_ompl/native/src/tree.cpp cbf_ompl/native/src/tree_index.cpp -o /tmp/tree_fuzz && /tmp/tree_fuzz
//
// prints "ok" and exits 0, or names the first mismatch and exits 1.
#include "tree.hpp"
#include <cstdio>
#include <random>
#include <cmath>
#include <set>
#include <stdexcept>
using namespace cbf;
int main() {
  for (int trial = 0; trial < 20; ++trial) {
    std::mt19937_64 rng(trial);
    std::uniform_real_distribution<double> U(-5, 5);
    std::uniform_int_distribution<int> L(0, 4);
    const int nx = 3, nu = 2;
    Tree t(nx, nu, trial % 2 ? 2 : 3);
    std::vector<double> X;
    auto pt = [&](double* q) { for (int k = 0; k < nx; ++k) q[k] = (trial % 3 == 0) ? (double)L(rng) : U(rng); };
    double q[3]; pt(q);
    t.add_vertex(q, -1, 0, 0, false, EdgeView{});
    X.insert(X.end(), q, q + 3);
    std::vector<double> es, ec, ed;
    auto mk = [&](int len) { es.assign(len * nx, 1.0); ec.assign((len - 1) * nu, 0.5); ed.assign(len - 1, 0.1); return EdgeView{es.data(), ec.data(), ed.data(), len}; };
    std::vector<bool> goal(1, false);
    for (int i = 1; i < 3000; ++i) {
      int op = L(rng);
      if (op <= 2 || t.size() < 3) {
        pt(q);
        std::int64_t p = std::uniform_int_distribution<std::int64_t>(0, t.size() - 1)(rng);
        bool g = (i % 11 == 0);
        t.add_vertex(q, p, t.costs().data()[p] + 1, 1, g, mk(2 + L(rng)));
        X.insert(X.end(), q, q + 3); goal.push_back(g);
      } else {
        std::int64_t j = std::uniform_int_distribution<std::int64_t>(1, t.size() - 1)(rng);
        std::int64_t p = std::uniform_int_distribution<std::int64_t>(0, t.size() - 1)(rng);
        try { t.reparent(j, p, t.costs().data()[p] + 1, 1, mk(2 + L(rng))); } catch (const std::invalid_argument&) {}
      }
      if (i % 97 == 0) {
        double qq[3]; pt(qq);
        auto nn = t.nearest(qq);
        std::int64_t bi = -1; double bd = INFINITY;
        int rd = t.ref_dim();
        std::vector<std::int64_t> ref;
        for (std::int64_t v = 0; v < t.size(); ++v) {
          if (goal[v]) continue;
          double s = 0; for (int k = 0; k < rd; ++k) { double d = qq[k] - X[v * 3 + k]; s += d * d; }
          if (s < bd) { bd = s; bi = v; }
          if (s <= 2.0) ref.push_back(v);
        }
        if (nn.first != bi || nn.second != bd) { std::printf("nearest mismatch\n"); return 1; }
        std::vector<std::int64_t> ids; std::vector<double> d2;
        t.near(qq, 2.0, ids, d2);
        if (ids != ref) { std::printf("near mismatch\n"); return 1; }
        const DensePath dp = t.dense_path(t.size() - 1);
        if (dp.states.size() != static_cast<std::size_t>(dp.len) * nx) { std::printf("path mismatch\n"); return 1; }
        // Costs after the delta propagation equal parent cost + edge arc.
        for (std::int64_t v = 1; v < t.size(); ++v) {
          const double c = t.costs().data()[v], pc = t.costs().data()[t.parents().data()[v]];
          if (std::fabs(c - (pc + t.arcs().data()[v])) > 1e-9) { std::printf("cost mismatch\n"); return 1; }
        }
      }
    }
    t.clear();
  }
  std::printf("ok\n");
  return 0;
}
