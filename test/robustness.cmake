# Robustness suites (issue 10): the disturbance pieces against their oracles, and the
# campaign app end to end (shard/merge byte for byte, determinism across --jobs, bad input).
slungload_add_gtest(test_disturbance SOURCES test_disturbance.cpp LIBS slungload::sim)

find_program(SLUNGLOAD_BASH bash)
if(TARGET campaign AND SLUNGLOAD_BASH)
  # SLUNGLOAD_CAMPAIGN_TEST_SECONDS: each flight's length (scripts/sanitize.sh: 0.5 s, the
  # 1.5 s flights took over 5 min under ASan+UBSan; every check is the same)
  # SLUNGLOAD_CAMPAIGN_TEST_RUNS: the campaign's runs (scripts/sanitize.sh: 3 instead of 5)
  set(SLUNGLOAD_CAMPAIGN_TEST_SECONDS 1.5 CACHE STRING "Flight time of the campaign_cli runs [s]")
  set(SLUNGLOAD_CAMPAIGN_TEST_RUNS 5 CACHE STRING "Runs of the campaign_cli campaigns (>= 3)")
  add_test(NAME campaign_cli
    COMMAND ${SLUNGLOAD_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/test_campaign.sh
            $<TARGET_FILE:campaign> ${CMAKE_CURRENT_BINARY_DIR}/campaign_cli
            ${SLUNGLOAD_CAMPAIGN_TEST_SECONDS} ${SLUNGLOAD_CAMPAIGN_TEST_RUNS})
  # COST: started first by a parallel ctest (the longest tests; under the sanitizers minutes)
  set_tests_properties(campaign_cli PROPERTIES TIMEOUT 1500 COST 1000 LABELS apps)
endif()

# The soak check, short: 60 s of MPC flight (5 s hover, then the figure-eight) in a 2 m/s
# wind with gusts, 10-s windows; campaign soak exits 1 when a check fails (an allocation in
# a control call, memory growth, drift, an incomplete flight). The hour: README.
# SLUNGLOAD_SOAK_SHORT_ARGS: scripts/sanitize.sh flies 9 s (0.5 s hover, 2.5-s windows: the
# ramp and two figure-eight windows, so every check runs: allocations, memory, drift; the 60 s
# flight took over 15 min under ASan+UBSan at -O1 on the loaded 2-core machine, 30 s about 5,
# 16 s 3).
set(SLUNGLOAD_SOAK_SHORT_ARGS "--duration;60;--hover;5;--window;10" CACHE STRING
    "Flight of the campaign_soak_short test (campaign soak options, a CMake list)")
if(TARGET campaign)
  add_test(NAME campaign_soak_short
    COMMAND campaign soak ${SLUNGLOAD_SOAK_SHORT_ARGS} --quiet
            --out ${CMAKE_CURRENT_BINARY_DIR}/campaign_soak_short)
  set_tests_properties(campaign_soak_short PROPERTIES TIMEOUT 1500 COST 1000 LABELS apps)
endif()

# The retried warm start on seed 1's run 112 (test_campaign_retry.sh): two 3-s replays, with
# and without the retry. Not in the sanitizer subset (a CVODE flight of the full MPC).
if(TARGET campaign AND SLUNGLOAD_BASH AND NOT SLUNGLOAD_SANITIZER_SUBSET)
  add_test(NAME campaign_replay_retry
    COMMAND ${SLUNGLOAD_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/test_campaign_retry.sh
            $<TARGET_FILE:campaign> ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_retry)
  set_tests_properties(campaign_replay_retry PROPERTIES TIMEOUT 300 LABELS apps)
  # The MPC on seed 1's five recorded slack cases (test_campaign_taut.sh): six 3-s replays.
  add_test(NAME campaign_replay_taut
    COMMAND ${SLUNGLOAD_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/test_campaign_taut.sh
            $<TARGET_FILE:campaign> ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_taut)
  set_tests_properties(campaign_replay_taut PROPERTIES TIMEOUT 600 LABELS apps)
  # The feedback's tension guard on seed 2's run 54 (the observer told no rotor lag) and seed
  # 7's run 66 (the default MPC) with 8 ms latency (test_campaign_guard.sh): four 3-s replays,
  # with and without the guard.
  add_test(NAME campaign_replay_guard
    COMMAND ${SLUNGLOAD_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/test_campaign_guard.sh
            $<TARGET_FILE:campaign> ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_guard)
  set_tests_properties(campaign_replay_guard PROPERTIES TIMEOUT 300 LABELS apps)
  # The observer told a 20 ms rotor lag (the default) on seed 2's run 54 and seed 5's run 56
  # with 8 ms latency, the guard off (test_campaign_rotor_lag.sh): four 3-s replays, told
  # 20 ms and told none.
  add_test(NAME campaign_replay_rotor_lag
    COMMAND ${SLUNGLOAD_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/test_campaign_rotor_lag.sh
            $<TARGET_FILE:campaign> ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_rotor_lag)
  set_tests_properties(campaign_replay_rotor_lag PROPERTIES TIMEOUT 300 LABELS apps)
  # the campaign's model oracle (--oracle) on seed 7's run 143, told and not told
  # (test_campaign_oracle.sh): two 11-s replays.
  add_test(NAME campaign_replay_oracle
    COMMAND ${SLUNGLOAD_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/test_campaign_oracle.sh
            $<TARGET_FILE:campaign> ${CMAKE_CURRENT_BINARY_DIR}/campaign_replay_oracle)
  set_tests_properties(campaign_replay_oracle PROPERTIES TIMEOUT 300 LABELS apps)
endif()
