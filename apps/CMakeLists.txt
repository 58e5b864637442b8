add_executable(model_eval model_eval.cpp)
target_link_libraries(model_eval PRIVATE slungload::core slungload_io slungload_warnings CLI11::CLI11)
install(TARGETS model_eval RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
include(${CMAKE_CURRENT_SOURCE_DIR}/spiral_sim.cmake)

# The figure-eight envelope (docs/references.md): quasi-static tensions and an iLQR plan.
add_executable(reference_envelope reference_envelope.cpp)
target_link_libraries(reference_envelope PRIVATE slungload::core slungload_instances
  slungload_warnings CLI11::CLI11)
if(SLUNGLOAD_SANITIZER_SUBSET)  # no test runs it: not built by the sanitizer stage (52 s)
  set_target_properties(reference_envelope PROPERTIES EXCLUDE_FROM_ALL ON)
endif()
include(${CMAKE_CURRENT_SOURCE_DIR}/campaign.cmake)
