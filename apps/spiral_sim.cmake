# spiral_sim needs the CVODE plant and the Ipopt trim.
# Its command line (spiral_sim_cli.cpp) is a library of its own: spiral_sim and the fuzz
# target's replay executable (test/fuzz/fuzz.cmake) link the one compiled copy.
add_library(spiral_sim_cli STATIC spiral_sim_cli.cpp)
target_include_directories(spiral_sim_cli PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(spiral_sim_cli PUBLIC slungload::core slungload_io CLI11::CLI11
  PRIVATE slungload_warnings)
if(TARGET slungload_sim AND TARGET slungload_trim)
  add_executable(spiral_sim spiral_sim.cpp)
  target_link_libraries(spiral_sim PRIVATE spiral_sim_cli slungload::core slungload::sim
    slungload::trim slungload_io slungload_campaign slungload_warnings CLI11::CLI11
    nlohmann_json::nlohmann_json)
  # --mpc-latency measured: the replanner on a std::thread (mpc_thread.hpp)
  find_package(Threads REQUIRED)
  target_link_libraries(spiral_sim PRIVATE Threads::Threads)
  install(TARGETS spiral_sim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
