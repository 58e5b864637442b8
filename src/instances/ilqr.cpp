// The iLQR on the double slung-load model (dynamic storage, steady clock). See CMakeLists.txt.
#include "slungload/model/discrete.hpp"
#include "slungload/solvers/ilqr.hpp"

namespace slungload {
template class Ilqr<SlungLoadDiscrete>;
}  // namespace slungload
