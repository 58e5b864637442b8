# Robustness suites (issue 10): the disturbance pieces against their oracles, and the
# campaign app end to end (shard/merge byte for byte, determinism across --jobs, bad input).
slungload_add_gtest(test_disturbance SOURCES test_disturbance.cpp LIBS slungload::sim)

find_program(SLUNGLOAD_BASH bash)
if(TARGET campaign AND SLUNGLOAD_BASH)
  add_test(NAME campaign_cli
    COMMAND ${SLUNGLOAD_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/test_campaign.sh
            $<TARGET_FILE:campaign> ${CMAKE_CURRENT_BINARY_DIR}/campaign_cli)
  set_tests_properties(campaign_cli PROPERTIES TIMEOUT 900 LABELS apps)
endif()

# The soak check, short: 60 s of MPC flight (5 s hover, then the figure-eight) in a 2 m/s
# wind with gusts, 10-s windows; campaign soak exits 1 when a check fails (an allocation in
# a control call, memory growth, drift, an incomplete flight). The hour: README.
if(TARGET campaign)
  add_test(NAME campaign_soak_short
    COMMAND campaign soak --duration 60 --hover 5 --window 10 --quiet
            --out ${CMAKE_CURRENT_BINARY_DIR}/campaign_soak_short)
  set_tests_properties(campaign_soak_short PROPERTIES TIMEOUT 900 LABELS apps)
endif()
