# trim suites
slungload_add_gtest(test_trim SOURCES test_trim.cpp LIBS slungload::trim)
# White-box checks of the trim equations (Jacobian vs central differences) use the private
# header src/trim/equations.hpp; its functions are in the slungload_trim library.
target_include_directories(test_trim PRIVATE ${PROJECT_SOURCE_DIR}/src/trim)
