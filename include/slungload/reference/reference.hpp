#pragma once
// Payload references.
//
// A reference gives the payload's desired position p(t), velocity v(t) = dp/dt and
// acceleration a(t) = d2p/dt2 (world frame, m, m/s, m/s^2) for t >= 0. The full reference
// state x_ref(t) (26, eq. 9) is the trim state with the payload position and velocity
// replaced by p(t), v(t); every other entry (rope angles, attitudes, their rates) stays at
// the trim (reference_state below). Each reference must start at the trim's payload
// position: p(0) = the trim's (xP, yP, zP) (the apps check it and name the key).
//
// Implementations here: SpiralReference (section 4 of the paper, the default) and
// HoverReference. FigureEightReference and SplineReference (a payload path given as points)
// are in reference_paths.hpp. sample() is noexcept, allocation-free and const, so a
// reference may be shared by several controllers and threads.
#include <cmath>

#include "slungload/model/state.hpp"

namespace slungload {

/// Payload position, velocity and acceleration at one time.
struct PayloadSample {
  Vector3 position = Vector3::Zero();      ///< [m]
  Vector3 velocity = Vector3::Zero();      ///< [m/s]
  Vector3 acceleration = Vector3::Zero();  ///< [m/s^2]
};

/// The reference interface (virtual: the apps choose the reference at run time; a flight
/// stack may implement its own). The destructor is protected and not virtual: the core never
/// owns or deletes a reference through this interface, so a reference's vtable holds no
/// deleting destructor and a firmware using one links without operator delete (the apps own
/// theirs through a type-erasing handle, src/io/reference_factory.hpp).
class PayloadReference {
 public:
  /// The payload's desired motion at time t >= 0 [s]. Must be finite for every t >= 0.
  virtual void sample(double t, PayloadSample& s) const noexcept = 0;
  /// Short name for logs and summaries ("spiral", "hover", ...).
  virtual const char* name() const noexcept = 0;

 protected:
  PayloadReference() = default;
  PayloadReference(const PayloadReference&) = default;
  PayloadReference& operator=(const PayloadReference&) = default;
  ~PayloadReference() = default;
};

/// x_ref = x_trim with the payload position and velocity replaced by the sample's.
inline void reference_state(const PayloadSample& s, const VectorX& x_trim, VectorX& x_ref) {
  x_ref = x_trim;
  for (int i = 0; i < 3; ++i) {
    x_ref(x_pos(qi::kXP + i)) = s.position(i);
    x_ref(x_vel(qi::kXP + i)) = s.velocity(i);
  }
}

/// x_ref(t) of a reference (see the top of this file).
inline void reference_state(const PayloadReference& r, const VectorX& x_trim, double t,
                            VectorX& x_ref) {
  PayloadSample s;
  r.sample(t, s);
  reference_state(s, x_trim, x_ref);
}

// ---- the paper's spiral ---------------------------------------------------------------------
// Section 4:
//   x_d = r t sin(w t),  y_d = r t cos(w t),  z_d = z0 + c t        (paper: r = 0.2, w = 0.3,
//                                                                     z0 = 1, c = 0.1)
// with the analytic derivatives
//   xd_d  = r sin(w t) + r w t cos(w t),        yd_d  = r cos(w t) - r w t sin(w t),   zd_d = c
//   xdd_d = 2 r w cos(w t) - r w^2 t sin(w t),  ydd_d = -2 r w sin(w t) - r w^2 t cos(w t),
//   zdd_d = 0.
// The spiral starts at (0, 0, z0); the trim's payload position must be there.

struct SpiralSpec {
  double radius_rate = 0.2;   ///< r [m/s]: the radius grows as r t
  double angular_rate = 0.3;  ///< w [rad/s]
  double z0 = 1.0;            ///< initial height [m]
  double climb_rate = 0.1;    ///< c [m/s]
};

/// Payload position, velocity and acceleration of the spiral at time t.
inline void spiral_payload(const SpiralSpec& s, double t, PayloadSample& out) noexcept {
  const double w = s.angular_rate, r = s.radius_rate;
  const double sw = std::sin(w * t), cw = std::cos(w * t);
  out.position << r * t * sw, r * t * cw, s.z0 + s.climb_rate * t;
  out.velocity << r * sw + r * w * t * cw, r * cw - r * w * t * sw, s.climb_rate;
  out.acceleration << 2.0 * r * w * cw - r * w * w * t * sw,
      -2.0 * r * w * sw - r * w * w * t * cw, 0.0;
}

/// Payload position and velocity of the spiral at time t.
inline void spiral_payload(const SpiralSpec& s, double t, Vector3& pos, Vector3& vel) noexcept {
  PayloadSample out;
  spiral_payload(s, t, out);
  pos = out.position;
  vel = out.velocity;
}

class SpiralReference final : public PayloadReference {
 public:
  explicit SpiralReference(const SpiralSpec& spec = SpiralSpec{}) : spec_(spec) {}
  void sample(double t, PayloadSample& s) const noexcept override { spiral_payload(spec_, t, s); }
  const char* name() const noexcept override { return "spiral"; }
  const SpiralSpec& spec() const noexcept { return spec_; }

 private:
  SpiralSpec spec_;
};

/// Full reference state of the spiral at time t (the trim state with the payload position and
/// velocity replaced). x_trim must be the trim at the spiral's start (t = 0).
inline void spiral_reference(const SpiralSpec& s, const VectorX& x_trim, double t,
                             VectorX& x_ref) {
  PayloadSample ps;
  spiral_payload(s, t, ps);
  reference_state(ps, x_trim, x_ref);
}

// ---- hover ------------------------------------------------------------------------------------

/// Hold the payload at a fixed point (zero velocity and acceleration).
class HoverReference final : public PayloadReference {
 public:
  explicit HoverReference(const Vector3& position) : position_(position) {}
  void sample(double, PayloadSample& s) const noexcept override {
    s.position = position_;
    s.velocity.setZero();
    s.acceleration.setZero();
  }
  const char* name() const noexcept override { return "hover"; }
  const Vector3& position() const noexcept { return position_; }

 private:
  Vector3 position_;
};

}  // namespace slungload
