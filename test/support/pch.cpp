// The owner of the suites' precompiled header (test/CMakeLists.txt, slungload_test_pch): the
// header is built once from this empty unit and every suite reuses it.
