slungload_add_gtest(test_smoke SOURCES test_smoke.cpp)
