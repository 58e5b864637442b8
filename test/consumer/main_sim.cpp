// Links slungload::sim from the installed tree and integrates 0.1 s of free fall.
#include <cmath>
#include <cstdio>

#include <slungload/sim/cvode_plant.hpp>

int main() {
  slungload::sim::PlantOptions o;
  o.check_tension = false;
  slungload::sim::CvodePlant plant(slungload::Params{}, o);
  slungload::VectorX x = slungload::VectorX::Zero();
  x(slungload::x_pos(slungload::qi::kZP)) = 1.0;
  x(slungload::x_pos(slungload::qi::kAlpha1)) = 1.5707963267948966;
  x(slungload::x_pos(slungload::qi::kBeta1)) = 0.7853981633974483;
  x(slungload::x_pos(slungload::qi::kAlpha2)) = 1.5707963267948966;
  x(slungload::x_pos(slungload::qi::kBeta2)) = -0.7853981633974483;
  if (!plant.reset(0.0, x).ok()) return 1;
  if (!plant.advance(slungload::VectorU::Zero(), 0.1).ok()) return 1;
  const double z = plant.state()(slungload::x_pos(slungload::qi::kZP));
  std::printf("z after 0.1 s of free fall: %.9f\n", z);
  return std::abs(z - (1.0 - 0.5 * 9.81 * 0.01)) < 1e-6 ? 0 : 1;
}
