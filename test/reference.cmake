# reference suites
# The figure-eight and the cubic-spline path (reference_paths.hpp): finite differences,
# measured peaks, polynomial reproduction, knot continuity, no heap in sample().
slungload_add_gtest(test_reference HEAP_GUARD SOURCES test_reference.cpp)

# The CSV path reader (src/io/reference_csv.*): the line of every bad row, a good file and
# the committed example configs/paths/example_path.csv.
if(SLUNGLOAD_BUILD_APPS)
  slungload_add_gtest(test_reference_csv SOURCES test_reference_csv.cpp LIBS slungload_io)
  target_compile_definitions(test_reference_csv PRIVATE
    SLUNGLOAD_EXAMPLE_PATH="${PROJECT_SOURCE_DIR}/configs/paths/example_path.csv")
endif()

# The quasi-static reference shape (reference_shape.hpp): a relative equilibrium of the model
# under a constant acceleration, the trim at rest, rates vs a finer difference, no-equilibrium.
if(NOT SLUNGLOAD_SANITIZER_SUBSET)  # pure fixed-size numerics (test/CMakeLists.txt)
  slungload_add_gtest(test_reference_shape SOURCES test_reference_shape.cpp)
endif()
