# ilqr suites (box QP, iLQR, no-allocation proof, Ipopt cross-check)
slungload_add_gtest(test_ilqr SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_ilqr.cpp)

# solve() must not touch the heap: the heap guard (support/heap_guard.hpp) sees every
# malloc-family call of the process, those of the solver in slungload_instances included.
slungload_add_gtest(test_ilqr_noalloc HEAP_GUARD
  SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_ilqr_noalloc.cpp)

if(SLUNGLOAD_WITH_IPOPT)
  # direct transcription of the same discrete problem, solved by Ipopt (MUMPS)
  slungload_add_gtest(test_ilqr_ipopt SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_ilqr_ipopt.cpp
    LIBS PkgConfig::IPOPT)
endif()

# the truth of the iLQR's statuses on small models: exact symmetry of P, the clamped
# expected decrease against the exact LQ change, convergence beside a small feedforward,
# regularisation on a nonconvex and a badly scaled problem, the linearisation cache
slungload_add_gtest(test_ilqr_truth SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_ilqr_truth.cpp)
# the slung load: the LQR warm start from an offset, the DARE terminal weight, the compact
# linearisation cache against the uncached path
slungload_add_gtest(test_ilqr_spiral SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_ilqr_spiral.cpp)
# stage constraints (augmented Lagrangian): a closed-form KKT optimum, a constraint that never
# binds, the slung load's tension floor and an infeasible start
slungload_add_gtest(test_ilqr_constraints SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_ilqr_constraints.cpp)
# the graded knot grid (knot_grid.hpp): the period forms of the model, the graded iLQR's cost
# and optimum against a rollout and finite differences written out in the test, the plan law's
# lookup, the graded MPC against the uniform one of the same look-ahead
slungload_add_gtest(test_knot_grid SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_knot_grid.cpp)
