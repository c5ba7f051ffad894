#include "core/Box.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace rheodem::core {

Box::Box(const Vec3& lengths, double shear_rate, double strain)
    : lengths_(lengths), tilt_(strain * lengths.y), shear_rate_(shear_rate) {
  if (!(lengths.x > 0 && lengths.y > 0 && lengths.z > 0)) throw std::invalid_argument("box lengths must be positive");
  if (std::abs(tilt_) > 0.5 * lengths.x) throw std::invalid_argument("box tilt |strain * Ly| must not exceed Lx / 2");
}

namespace {
// floor() of a fractional coordinate as an image count, guarding the round-off case s == 1 after subtraction.
inline std::int32_t image_of(double& s) {
  const double f = std::floor(s);
  s -= f;
  if (s >= 1.0) {  // s was -tiny: s - floor(s) rounds to exactly 1
    s = 0.0;
    return static_cast<std::int32_t>(f) + 1;
  }
  return static_cast<std::int32_t>(f);
}
}  // namespace

Int3 Box::wrap(Vec3& x) const {
  Vec3 s = to_fractional(x);
  Int3 n;
  n.x = image_of(s.x);
  n.y = image_of(s.y);
  n.z = image_of(s.z);
  x = from_fractional(s);
  return n;
}

Int3 Box::wrap(Vec3& x, Vec3& v) const {
  const Int3 n = wrap(x);
  v -= image_velocity_shift(n);
  return n;
}

Int3 Box::wrap_orthogonal(Vec3& x, Vec3& v) const {
  // y first: crossing a y face shifts x by the tilt (and v by γ̇ Ly). The image count comes from the guarded floor,
  // and the shifts are applied exactly; only a coordinate left at L (or −0) by round-off is nudged by one ulp.
  Int3 n;
  double sy = x.y / lengths_.y;
  n.y = image_of(sy);
  x -= image_shift({0, n.y, 0});
  v -= image_velocity_shift({0, n.y, 0});
  double sx = x.x / lengths_.x, sz = x.z / lengths_.z;
  n.x = image_of(sx);
  n.z = image_of(sz);
  x.x -= n.x * lengths_.x;
  x.z -= n.z * lengths_.z;
  for (int a = 0; a < 3; ++a) x[a] = std::clamp(x[a], 0.0, std::nextafter(lengths_[a], 0.0));
  return n;
}

Vec3 Box::face_spacing() const {
  const double g = strain();
  return {lengths_.x / std::sqrt(1.0 + g * g), lengths_.y, lengths_.z};
}

bool Box::advance(double dt) {
  const double dtilt = shear_rate_ * lengths_.y * dt;
  tilt_ += dtilt;
  total_strain_ += dtilt / lengths_.y;
  if (tilt_ > 0.5 * lengths_.x) {
    tilt_ -= lengths_.x;
    ++flip_count_;
    return true;
  }
  if (tilt_ < -0.5 * lengths_.x) {
    tilt_ += lengths_.x;
    ++flip_count_;
    return true;
  }
  return false;
}

}  // namespace rheodem::core
