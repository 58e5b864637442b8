// Must NOT compile (ctest dare_refuses_float): the DARE's tolerances and PBH decisions sit
// below float's resolution, so DareSolver refuses a float scalar at compile time (dare.hpp).
#include "slungload/solvers/dare.hpp"

int main() {
  slungload::DareSolver<2, 1, float> solver;
  (void)solver;
  return 0;
}
