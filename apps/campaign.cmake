# campaign: the seeded Monte Carlo robustness campaign (src/campaign is its library:
# slungload_campaign, the controller set-up and the run engine; the app is the command line).
if(TARGET slungload_sim AND TARGET slungload_trim)
  add_library(slungload_campaign STATIC
    ${PROJECT_SOURCE_DIR}/src/campaign/campaign.cpp
    ${PROJECT_SOURCE_DIR}/src/campaign/controllers.cpp
    ${PROJECT_SOURCE_DIR}/src/campaign/soak.cpp)
  target_include_directories(slungload_campaign PUBLIC ${PROJECT_SOURCE_DIR}/src/campaign)
  target_link_libraries(slungload_campaign PUBLIC slungload::core slungload::sim slungload::trim
    slungload_io slungload_instances nlohmann_json::nlohmann_json PRIVATE slungload_warnings)
  find_package(Threads REQUIRED)
  target_link_libraries(slungload_campaign PUBLIC Threads::Threads)

  add_executable(campaign campaign.cpp)
  target_link_libraries(campaign PRIVATE slungload_campaign slungload_warnings CLI11::CLI11)
  install(TARGETS campaign RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
