#pragma once
// A hook through which a solver hands independent per-knot work to an executor of the
// caller's choosing (no threads here: the core's solvers stay single-threaded unless given
// one). The iLQR uses it to linearise the knots of a backward pass before the (sequential)
// Riccati recursion (ilqr.hpp set_parallel_for); control/knot_worker.hpp is an executor with
// one worker thread beside the caller's.
//
// Contract of run(ctx, task, arg, n): calls task(arg, begin, end) over disjoint ranges that
// cover [0, n) exactly once, on any threads, and returns when every call has returned. A
// task writes only the entries of its range, so the result does not depend on the split:
// the solver's output is bit for bit that of the single-threaded path.
namespace slungload {

struct ParallelFor {
  using Task = void (*)(void* arg, int begin, int end);
  using Run = void (*)(void* ctx, Task task, void* arg, int n);
  Run run = nullptr;  ///< null: the solver does the work itself, in order
  void* ctx = nullptr;
  bool enabled() const noexcept { return run != nullptr; }
};

}  // namespace slungload
