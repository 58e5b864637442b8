// The discrete slung-load model in double (host) and float (the firmware's scalar, for the
// host tests of the float controller). See CMakeLists.txt.
#include "slungload/model/discrete.hpp"

namespace slungload {
template class BasicSlungLoadDiscrete<double>;
template class BasicSlungLoadDiscrete<float>;
}  // namespace slungload
