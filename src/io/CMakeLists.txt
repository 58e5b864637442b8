# slungload_io: CSV and config I/O for the apps (not part of the embedded core).
add_library(slungload_io STATIC csv.cpp config.cpp run_output.cpp reference_factory.cpp
  reference_csv.cpp)
target_include_directories(slungload_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(slungload_io PUBLIC slungload::core nlohmann_json::nlohmann_json
  tomlplusplus::tomlplusplus PRIVATE slungload_warnings)
