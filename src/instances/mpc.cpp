// The MPC on the double slung-load model (steady clock, dynamic storage). See CMakeLists.txt.
#include "slungload/model/discrete.hpp"
#include "slungload/control/mpc.hpp"

namespace slungload {
template class Mpc<SlungLoadDiscrete>;
}  // namespace slungload
