// The iLQR on the double slung-load model (dynamic storage, steady clock). See CMakeLists.txt.
#include "slungload/discrete.hpp"
#include "slungload/ilqr.hpp"

namespace slungload {
template class Ilqr<SlungLoadDiscrete>;
}  // namespace slungload
