# spiral_sim writes identical files on two runs with --no-timing (issue 10, section 3): every
# controller (--controller all), 2 s of the spiral and of the figure-eight, diff -r.
# SLUNGLOAD_DETERMINISM_SECONDS: each flight's length (scripts/sanitize.sh: 1 s, the same
# controllers, files and diff; 2 s took 150 s of the sanitizer stage).
set(SLUNGLOAD_DETERMINISM_SECONDS 2 CACHE STRING "Flight time of the spiral_sim_determinism runs [s]")
find_program(SLUNGLOAD_SH sh)
find_program(SLUNGLOAD_DIFF diff)
if(TARGET spiral_sim AND SLUNGLOAD_SH AND SLUNGLOAD_DIFF)
  add_test(NAME spiral_sim_determinism
    COMMAND ${SLUNGLOAD_SH} ${CMAKE_CURRENT_LIST_DIR}/test_spiral_sim_determinism.sh
            $<TARGET_FILE:spiral_sim> ${CMAKE_CURRENT_BINARY_DIR}/spiral_sim_determinism
            ${SLUNGLOAD_DETERMINISM_SECONDS})
  set_tests_properties(spiral_sim_determinism PROPERTIES TIMEOUT 900 COST 500 LABELS apps)
endif()
