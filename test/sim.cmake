# sim suites
slungload_add_gtest(test_plant SOURCES test_plant.cpp LIBS slungload::sim)
