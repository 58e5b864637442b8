# model suites: independent oracles for model.hpp, the closed-form Jacobian (model_jacobian.hpp)
# and parameter checks.
slungload_add_gtest(test_params SOURCES test_params.cpp)
if(NOT SLUNGLOAD_SANITIZER_SUBSET)  # pure fixed-size numerics (test/CMakeLists.txt)
  slungload_add_gtest(test_model_oracles SOURCES test_model_oracles.cpp)
  slungload_add_gtest(test_model_jacobian SOURCES test_model_jacobian.cpp)
endif()
