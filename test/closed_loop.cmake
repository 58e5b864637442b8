# closed_loop suites
