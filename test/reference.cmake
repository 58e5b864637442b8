# reference suites
