// Fixed-size vectors and the few operations the steering core needs.
#pragma once
#include <array>
#include <cmath>

namespace cbf {

template <int N>
using Vec = std::array<double, N>;

template <int N>
inline double dot(const Vec<N>& a, const Vec<N>& b) {
  double s = 0.0;
  for (int i = 0; i < N; ++i) s += a[i] * b[i];
  return s;
}

// sqrt of the sum of squares (as numpy's norms; no hypot: the magnitudes here
// never come near overflow, and hypot costs several times more).
template <int N>
inline double norm(const Vec<N>& a) {
  return std::sqrt(dot<N>(a, a));
}

template <int N>
inline Vec<N> sub(const Vec<N>& a, const Vec<N>& b) {
  Vec<N> out{};
  for (int i = 0; i < N; ++i) out[i] = a[i] - b[i];
  return out;
}

inline double clip(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

// Python's float %: the result takes the sign of the divisor.
inline double py_mod(double a, double b) {
  double m = std::fmod(a, b);
  if (m != 0.0) {
    if ((b < 0.0) != (m < 0.0)) m += b;
  } else {
    m = std::copysign(0.0, b);
  }
  return m;
}

constexpr double kPi = 3.14159265358979323846;

// Wrap an angle to [-pi, pi), as Robot.wrap does.
inline double wrap_angle(double a) { return py_mod(a + kPi, 2.0 * kPi) - kPi; }

}  // namespace cbf
