# spiral_sim needs the CVODE plant and the Ipopt trim.
if(TARGET slungload_sim AND TARGET slungload_trim)
  add_executable(spiral_sim spiral_sim.cpp spiral_sim_cli.cpp)
  target_link_libraries(spiral_sim PRIVATE slungload::core slungload::sim slungload::trim
    slungload_io slungload_campaign slungload_warnings CLI11::CLI11 nlohmann_json::nlohmann_json)
  install(TARGETS spiral_sim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
