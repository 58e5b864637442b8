// The DARE of the slung load (26 states, 8 inputs) in double. See CMakeLists.txt.
#include "slungload/solvers/dare.hpp"
#include "slungload/model/state.hpp"

namespace slungload {
static_assert(kNx == 26 && kNu == 8, "dare.hpp declares DareSolver<26, 8, double> extern");
template class DareSolver<kNx, kNu, double>;
}  // namespace slungload
