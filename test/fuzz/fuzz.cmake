# The fuzz targets of the four input surfaces (one LLVMFuzzerTestOneInput per file here):
#   fuzz_config            the TOML experiment config (io::parse_config + io::validate)
#   fuzz_spiral_sim_cli    spiral_sim's command line (parse_spiral_sim_cli, parse_offset/state)
#   fuzz_model_eval_csv    model_eval's CSV (io::read_numeric_table, 34 columns)
#   fuzz_reference_csv     the reference path CSV (io::read_reference_csv)
# Every build: a replay executable per target (replay_main.cpp) and a ctest fuzz_replay_<t>
# that runs the committed corpus (corpus/<t>/) and the regression inputs the fuzzers found
# (regressions/<t>/) through it. With SLUNGLOAD_FUZZ=ON (clang only; scripts/fuzz.sh) also the
# libFuzzer binaries fuzz_<t>, built with -fsanitize=fuzzer,address,undefined from the parser
# sources themselves, so that coverage and the sanitizers see the parsers (toml++ is compiled
# in header-only mode there, instead of Debian's shared library, for the same reason).
set(_fz ${CMAKE_CURRENT_LIST_DIR})
set(_io ${PROJECT_SOURCE_DIR}/src/io)
set(_fz_sources_config ${_io}/config.cpp)
set(_fz_sources_spiral_sim_cli ${PROJECT_SOURCE_DIR}/apps/spiral_sim_cli.cpp ${_io}/csv.cpp)
set(_fz_sources_model_eval_csv ${_io}/csv.cpp)
set(_fz_sources_reference_csv ${_io}/reference_csv.cpp ${_io}/csv.cpp)

foreach(t config spiral_sim_cli model_eval_csv reference_csv)
  add_executable(fuzz_${t}_replay ${_fz}/fuzz_${t}.cpp ${_fz}/replay_main.cpp)
  target_link_libraries(fuzz_${t}_replay PRIVATE slungload::core slungload_io slungload_warnings)
  target_include_directories(fuzz_${t}_replay PRIVATE ${_io} ${PROJECT_SOURCE_DIR}/apps)
  add_test(NAME fuzz_replay_${t}
    COMMAND fuzz_${t}_replay ${_fz}/corpus/${t} ${_fz}/regressions/${t})
  set_tests_properties(fuzz_replay_${t} PROPERTIES TIMEOUT 120 LABELS fuzz)
  if(SLUNGLOAD_FUZZ)
    add_executable(fuzz_${t} ${_fz}/fuzz_${t}.cpp ${_fz_sources_${t}})
    target_link_libraries(fuzz_${t} PRIVATE slungload::core slungload_warnings
      nlohmann_json::nlohmann_json)
    target_include_directories(fuzz_${t} PRIVATE ${_io} ${PROJECT_SOURCE_DIR}/apps)
    target_compile_options(fuzz_${t} PRIVATE -fsanitize=fuzzer,address,undefined
      -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer,address,undefined)
  endif()
endforeach()
target_link_libraries(fuzz_spiral_sim_cli_replay PRIVATE spiral_sim_cli)
if(SLUNGLOAD_FUZZ)
  target_link_libraries(fuzz_spiral_sim_cli PRIVATE CLI11::CLI11)
  get_target_property(_toml_inc tomlplusplus::tomlplusplus INTERFACE_INCLUDE_DIRECTORIES)
  target_include_directories(fuzz_config PRIVATE ${_toml_inc})
  target_compile_definitions(fuzz_config PRIVATE TOML_HEADER_ONLY=1)
endif()

# The fuzzers' findings as unit tests (test_fuzz_regressions.cpp).
slungload_add_gtest(test_fuzz_regressions SOURCES ${_fz}/test_fuzz_regressions.cpp
  LIBS slungload_io)
target_include_directories(test_fuzz_regressions PRIVATE ${_io})
target_compile_definitions(test_fuzz_regressions PRIVATE SLUNGLOAD_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
