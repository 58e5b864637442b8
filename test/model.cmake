# model suites: independent oracles for include/slungload/model.hpp and parameter checks.
slungload_add_gtest(test_model_oracles SOURCES test_model_oracles.cpp)
slungload_add_gtest(test_params SOURCES test_params.cpp)
