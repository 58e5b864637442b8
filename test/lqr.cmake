# lqr suites: the DARE on small problems against closed forms and fixed-point sweeps, the
# slung-load LQR at the hover trim, and the linearisation contract (continuous and discrete
# Jacobians against central differences, the discrete gains against a zero-order hold).
slungload_add_gtest(test_lqr HEAP_GUARD SOURCES test_lqr.cpp)
if(NOT SLUNGLOAD_SANITIZER_SUBSET)  # pure fixed-size numerics (test/CMakeLists.txt)
  slungload_add_gtest(test_dare SOURCES test_dare.cpp)
  slungload_add_gtest(test_linearization SOURCES test_linearization.cpp)
endif()

# The float DARE is refused at compile time with a message (dare.hpp): compiling a use of it
# must fail, and say why. Only the message counts (PASS_REGULAR_EXPRESSION), so a compiler
# that failed for another reason would not pass.
get_target_property(_eigen_inc Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
add_test(NAME dare_refuses_float
  COMMAND ${CMAKE_CXX_COMPILER} -std=c++17 -fsyntax-only -I${PROJECT_SOURCE_DIR}/include
          -I${_eigen_inc} ${CMAKE_CURRENT_LIST_DIR}/compile_fail/dare_float.cpp)
set_tests_properties(dare_refuses_float PROPERTIES
  PASS_REGULAR_EXPRESSION "DareSolver needs double")
