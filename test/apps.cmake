# apps suites: model_eval (the binary, driven by a shell script), its CSV layer, and the
# experiment configuration.

# The CSV reader/writer of src/io (unit level).
slungload_add_gtest(test_model_eval SOURCES test_model_eval.cpp LIBS slungload_io)

# The experiment configuration of src/io (TOML reader, validate, to_json); it also loads the
# committed configs/spiral.toml, found through SLUNGLOAD_SOURCE_DIR.
slungload_add_gtest(test_config SOURCES test_config.cpp LIBS slungload_io)
target_compile_definitions(test_config PRIVATE SLUNGLOAD_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The binary end to end: 197 columns, symmetric M, M qdd = f, 17 digits, stdin/file/'-',
# malformed inputs (exit 2, line and column on stderr, nothing on stdout), singular rows and
# non-finite results (exit 2, the line on stderr, nothing on stdout). POSIX sh
# and awk; skipped where no sh exists.
find_program(SLUNGLOAD_SH sh)
if(SLUNGLOAD_SH)
  add_test(NAME model_eval_cli
    COMMAND ${SLUNGLOAD_SH} ${CMAKE_CURRENT_SOURCE_DIR}/test_model_eval.sh
            $<TARGET_FILE:model_eval> ${CMAKE_CURRENT_BINARY_DIR}/model_eval_cli)
  set_tests_properties(model_eval_cli PROPERTIES TIMEOUT 60 LABELS apps)
endif()
