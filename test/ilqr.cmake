# ilqr suites (box QP, iLQR, no-allocation proof, Ipopt cross-check)
slungload_add_gtest(test_ilqr SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_ilqr.cpp)

# solve() must not touch the heap: Eigen's runtime check plus a counting global operator new
# and, with GNU ld, --wrap for malloc/calloc/realloc (the core is header-only, so every call
# from Eigen and the solver is compiled into this executable and gets routed to the wrappers).
slungload_add_gtest(test_ilqr_noalloc NO_EXTERN_TEMPLATES
  SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_ilqr_noalloc.cpp)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang" AND NOT APPLE)
  target_link_options(test_ilqr_noalloc PRIVATE
    -Wl,--wrap=malloc -Wl,--wrap=calloc -Wl,--wrap=realloc)
  target_compile_definitions(test_ilqr_noalloc PRIVATE SLUNGLOAD_TEST_WRAP_MALLOC=1)
endif()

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
