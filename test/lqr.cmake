# lqr suites: the DARE on small problems against closed forms and fixed-point sweeps, the
# slung-load LQR at the hover trim, and the linearisation contract (continuous and discrete
# Jacobians against central differences, the discrete gains against a zero-order hold).
slungload_add_gtest(test_lqr HEAP_GUARD SOURCES test_lqr.cpp)
if(NOT SLUNGLOAD_SANITIZER_SUBSET)  # pure fixed-size numerics (test/CMakeLists.txt)
  slungload_add_gtest(test_dare SOURCES test_dare.cpp)
  slungload_add_gtest(test_linearization SOURCES test_linearization.cpp)
endif()
