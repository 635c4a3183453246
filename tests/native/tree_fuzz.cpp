// Randomised check of the native tree under AddressSanitizer and UBSan
// (not part of pytest: compiling with sanitizers takes about a minute here).
// Random inserts (lattice points with ties and duplicates, or uniform),
// reparents (cycles refused) and queries, compared with brute force; every
// edge read back equals the one given (compact edges: in odd trials a toy
// integrator is registered and most edges follow it, some do not; durations
// with and without a leading run):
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
namespace {
struct Toy final : EdgeIntegrator {
  void step(const double* q, const double* w, double dt, double* q1) const override {
    for (int k = 0; k < 3; ++k) q1[k] = q[k] + w[k % 2] * dt;
  }
  const char* key() const override { return "toy"; }
};
}  // namespace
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
    const bool compact = trial % 2 == 1;
    if (compact && trial % 4 == 1) t.set_integrator(std::make_shared<Toy>());  // before any edge
    Toy toy;
    std::vector<double> es, ec, ed;
    std::vector<DensePath> given(1);
    auto mk = [&](int len, std::int64_t parent) {
      es.resize(len * nx);
      ec.resize((len - 1) * nu);
      ed.resize(len - 1);
      for (int k = 0; k < nx; ++k) es[k] = t.states().data()[parent * nx + k];
      for (int k = 0; k < (len - 1) * nu; ++k) ec[k] = U(rng);
      for (int k = 0; k < len - 1; ++k) ed[k] = (k + 1 < len - 1 || L(rng) < 3) ? 0.05 : 0.01 * (1 + L(rng));
      const bool follow = compact && L(rng) > 0;
      for (int k = 1; k < len; ++k) {
        if (follow && L(rng) > 0) toy.step(&es[(k - 1) * nx], &ec[(k - 1) * nu], ed[k - 1], &es[k * nx]);
        else for (int j = 0; j < nx; ++j) es[k * nx + j] = U(rng);
      }
      if (L(rng) == 0) es[0] = U(rng);  // a first state that is not the parent's
      return EdgeView{es.data(), ec.data(), ed.data(), len};
    };
    auto copy = [&](const EdgeView& e) {
      DensePath d;
      d.len = e.len;
      d.states.assign(e.states, e.states + e.len * nx);
      d.controls.assign(e.controls, e.controls + (e.len - 1) * nu);
      d.durations.assign(e.durations, e.durations + e.len - 1);
      return d;
    };
    std::vector<bool> goal(1, false);
    for (int i = 1; i < 3000; ++i) {
      int op = L(rng);
      if (op <= 2 || t.size() < 3) {
        pt(q);
        std::int64_t p = std::uniform_int_distribution<std::int64_t>(0, t.size() - 1)(rng);
        bool g = (i % 11 == 0);
        const EdgeView e = mk(2 + L(rng) * 3, p);
        // Half the edges end where integration leads, half at the (lattice) point drawn.
        if (L(rng) < 2) for (int k = 0; k < nx; ++k) es[(e.len - 1) * nx + k] = q[k];
        for (int k = 0; k < nx; ++k) q[k] = e.states[(e.len - 1) * nx + k];
        t.add_vertex(q, p, t.costs().data()[p] + 1, 1, g, e);
        given.push_back(copy(e));
        X.insert(X.end(), q, q + 3); goal.push_back(g);
      } else {
        std::int64_t j = std::uniform_int_distribution<std::int64_t>(1, t.size() - 1)(rng);
        std::int64_t p = std::uniform_int_distribution<std::int64_t>(0, t.size() - 1)(rng);
        const EdgeView e = mk(2 + L(rng) * 3, p);
        try {
          t.reparent(j, p, t.costs().data()[p] + 1, 1, e);
          given[j] = copy(e);
        } catch (const std::invalid_argument&) {}
      }
      if (compact && trial % 4 == 3 && i == 1500) t.set_integrator(std::make_shared<Toy>());  // re-stores the edges
      if (i % 499 == 0 || i == 2999) {
        for (std::int64_t v = 1; v < t.size(); ++v) {
          const DensePath d = t.edge(v);
          if (d.states != given[v].states || d.controls != given[v].controls || d.durations != given[v].durations) {
            std::printf("edge mismatch at %lld\n", static_cast<long long>(v));
            return 1;
          }
        }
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
