if(TARGET slungload_sim AND TARGET slungload_trim)
  slungload_add_bench(bench_closed_loop SOURCES bench_closed_loop.cpp LIBS slungload::sim slungload::trim)
endif()
