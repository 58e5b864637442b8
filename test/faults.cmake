# faults and bad input (docs/faults.md): every controller's status and command per fault,
# recovery, and the CVODE plant's rope-slack and singular reports through run_closed_loop
slungload_add_gtest(test_faults SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_faults.cpp LIBS slungload::sim)
