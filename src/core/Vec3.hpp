// Small fixed-size vector and 3x3 tensor types used throughout the engine.
//
// They are plain aggregates (no alignment padding, trivially copyable) so that a particle field is one contiguous
// array of doubles that the halo exchange can pack with memcpy and the compiler can keep in registers.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>

namespace rheodem::core {

struct Vec3 {
  double x = 0.0, y = 0.0, z = 0.0;

  constexpr Vec3& operator+=(const Vec3& o) {
    x += o.x;
    y += o.y;
    z += o.z;
    return *this;
  }
  constexpr Vec3& operator-=(const Vec3& o) {
    x -= o.x;
    y -= o.y;
    z -= o.z;
    return *this;
  }
  constexpr Vec3& operator*=(double s) {
    x *= s;
    y *= s;
    z *= s;
    return *this;
  }
  constexpr double& operator[](int k) { return k == 0 ? x : (k == 1 ? y : z); }
  constexpr double operator[](int k) const { return k == 0 ? x : (k == 1 ? y : z); }
};

constexpr Vec3 operator+(Vec3 a, const Vec3& b) {
  return a += b;
}
constexpr Vec3 operator-(Vec3 a, const Vec3& b) {
  return a -= b;
}
constexpr Vec3 operator-(const Vec3& a) {
  return {-a.x, -a.y, -a.z};
}
constexpr Vec3 operator*(double s, Vec3 a) {
  return a *= s;
}
constexpr Vec3 operator*(Vec3 a, double s) {
  return a *= s;
}
constexpr double dot(const Vec3& a, const Vec3& b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
constexpr Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
constexpr double norm2(const Vec3& a) {
  return dot(a, a);
}
inline double norm(const Vec3& a) {
  return std::sqrt(dot(a, a));
}

struct Int3 {
  std::int32_t x = 0, y = 0, z = 0;
  constexpr std::int32_t& operator[](int k) { return k == 0 ? x : (k == 1 ? y : z); }
  constexpr std::int32_t operator[](int k) const { return k == 0 ? x : (k == 1 ? y : z); }
  friend constexpr bool operator==(const Int3&, const Int3&) = default;
};
constexpr Int3 operator+(const Int3& a, const Int3& b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}

/// Row-major 3x3 tensor, t[3*a + b] = T_ab.
struct Tensor3 {
  std::array<double, 9> t{};

  constexpr double& operator()(int a, int b) { return t[static_cast<std::size_t>(3 * a + b)]; }
  constexpr double operator()(int a, int b) const { return t[static_cast<std::size_t>(3 * a + b)]; }
  constexpr Tensor3& operator+=(const Tensor3& o) {
    for (std::size_t k = 0; k < 9; ++k) t[k] += o.t[k];
    return *this;
  }
  constexpr Tensor3& operator*=(double s) {
    for (auto& v : t) v *= s;
    return *this;
  }
  /// Adds a ⊗ b (T_ab += a_a b_b).
  constexpr void add_outer(const Vec3& a, const Vec3& b) {
    t[0] += a.x * b.x;
    t[1] += a.x * b.y;
    t[2] += a.x * b.z;
    t[3] += a.y * b.x;
    t[4] += a.y * b.y;
    t[5] += a.y * b.z;
    t[6] += a.z * b.x;
    t[7] += a.z * b.y;
    t[8] += a.z * b.z;
  }
  constexpr double trace() const { return t[0] + t[4] + t[8]; }
};

}  // namespace rheodem::core
