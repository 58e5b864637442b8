# closed-loop layer: runner, metrics, plan controller, discrete plant
slungload_add_gtest(test_closed_loop HEAP_GUARD SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_closed_loop.cpp)

# spiral_sim end to end (every reference, output layout, exit codes, no output on failure).
find_program(SLUNGLOAD_SH sh)
if(TARGET spiral_sim AND SLUNGLOAD_SH)
  add_test(NAME spiral_sim_cli
    COMMAND ${SLUNGLOAD_SH} ${CMAKE_CURRENT_LIST_DIR}/test_spiral_sim.sh
            $<TARGET_FILE:spiral_sim> ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/spiral_sim_cli)
  set_tests_properties(spiral_sim_cli PROPERTIES TIMEOUT 300 LABELS apps)
endif()

# the receding-horizon MPC
slungload_add_gtest(test_mpc HEAP_GUARD SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_mpc.cpp)
# Mpc.NoAllocationOver100000ControlSteps flies 20,000 steps under the sanitizers (205 s for
# 100,000 at -O1 with ASan+UBSan on the 2-core machine)
if(SLUNGLOAD_SANITIZER_SUBSET)
  target_compile_definitions(test_mpc PRIVATE SLUNGLOAD_NOALLOC_STEPS=20000)
endif()

# the disturbance observer's payload-mass and thrust estimate, alone and in the MPC
slungload_add_gtest(test_parameter_estimate HEAP_GUARD
  SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_parameter_estimate.cpp)

# the rope-tension guard of the MPC's feedback (control/tension_guard.hpp)
slungload_add_gtest(test_tension_guard HEAP_GUARD
  SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_tension_guard.cpp)

# the replanner on its own thread beside the feedback, and the triple buffer between them
# (also built and run under ThreadSanitizer by scripts/tsan.sh)
slungload_add_gtest(test_mpc_threads SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_mpc_threads.cpp)
find_package(Threads REQUIRED)
target_link_libraries(test_mpc_threads PRIVATE Threads::Threads)
set_tests_properties(${test_mpc_threads_TESTS} PROPERTIES LABELS threads)
