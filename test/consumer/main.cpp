// Uses only slungload::core from the installed tree: evaluates the model at rest with the
// rotors off and checks free fall of the whole system (payload acceleration = -g).
#include <cmath>
#include <cstdio>

#include <slungload/slungload.hpp>

int main() {
  const slungload::Params p;
  if (!slungload::validate(p).ok) return 1;
  slungload::VectorX x = slungload::VectorX::Zero();
  x(slungload::x_pos(slungload::qi::kAlpha1)) = 1.5707963267948966;
  x(slungload::x_pos(slungload::qi::kBeta1)) = 0.7853981633974483;
  x(slungload::x_pos(slungload::qi::kAlpha2)) = 1.5707963267948966;
  x(slungload::x_pos(slungload::qi::kBeta2)) = -0.7853981633974483;
  slungload::VectorX xdot;
  slungload::dynamics<double>(p, x, slungload::VectorU::Zero(), xdot);
  const double az = xdot(slungload::x_vel(slungload::qi::kZP));
  std::printf("free-fall payload acceleration %.6f m/s^2\n", az);
  return std::abs(az + p.gravity) < 1e-9 ? 0 : 1;
}
