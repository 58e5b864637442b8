// The MPC's replanner on its own thread (mpc_thread.hpp) beside the feedback, and the triple
// buffer and the ring between them (plan_exchange.hpp). Built and run in the normal test build and, by
// scripts/tsan.sh, under ThreadSanitizer (any report fails the run): the threads really run
// side by side here, the flights are paced against the clock.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <thread>
#include <vector>

#include "slungload/closed_loop/closed_loop.hpp"
#include "slungload/closed_loop/discrete_plant.hpp"
#include "slungload/closed_loop/real_time.hpp"
#include "slungload/control/mpc.hpp"
#include "slungload/control/knot_worker.hpp"
#include "slungload/control/mpc_thread.hpp"
#include "slungload/control/plan_exchange.hpp"
#include "slungload/reference/reference_paths.hpp"
#include "slungload/solvers/ilqr.hpp"

#include "support/mpc_fixture.hpp"

namespace {
using namespace slungload;
using SlMpc = Mpc<SlungLoadDiscrete>;
using Fixture = slungload::test::MpcFixture;
using WallClock = std::chrono::steady_clock;

struct Payload {
  std::int64_t seq = 0;
  std::int64_t words[255] = {};
};

TEST(TripleBuffer, TheReaderAlwaysSeesOneWholeValueAndTheNewest) {
  // The writer publishes values whose 256 words all hold its sequence number; the reader
  // acquires as fast as it can. A torn read (a slot written while read) shows words that
  // disagree; a reordering shows a sequence going back. Under TSan a race is also a report.
  TripleBuffer<Payload> tb;
  constexpr std::int64_t kValues = 200000;
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (std::int64_t s = 1; s <= kValues; ++s) {
      Payload& p = tb.back();
      p.seq = s;
      for (std::int64_t& w : p.words) w = s;
      tb.publish();
      // the writer may read what it published last (the MPC's warm start)
      if (tb.published().seq != s) std::abort();
    }
    done.store(true);
  });
  std::int64_t last = 0, acquired = 0, torn = 0, backwards = 0;
  while (true) {
    const bool finished = done.load();
    if (tb.acquire()) {
      ++acquired;
      const Payload& p = tb.front();
      for (std::int64_t w : p.words) torn += w != p.seq ? 1 : 0;
      backwards += p.seq <= last ? 1 : 0;
      last = p.seq;
    }
    if (finished && !tb.acquire()) break;
  }
  writer.join();
  if (tb.acquire()) last = tb.front().seq;
  std::printf("%lld values published, %lld acquired, last %lld\n",
              static_cast<long long>(kValues), static_cast<long long>(acquired),
              static_cast<long long>(last));
  EXPECT_EQ(torn, 0);
  EXPECT_EQ(backwards, 0);
  EXPECT_EQ(last, kValues);  // the newest always arrives
  EXPECT_GT(acquired, 0);
}

TEST(TripleBuffer, OneThreadSeesTheProtocol) {
  TripleBuffer<int> tb;
  EXPECT_FALSE(tb.acquire());
  EXPECT_FALSE(tb.has_front());
  EXPECT_FALSE(tb.has_published());
  tb.back() = 1;
  tb.publish();
  tb.back() = 2;
  tb.publish();  // 1 is overwritten unread
  EXPECT_EQ(tb.published(), 2);
  EXPECT_TRUE(tb.acquire());
  EXPECT_EQ(tb.front(), 2);
  EXPECT_FALSE(tb.acquire());  // nothing new
  EXPECT_EQ(tb.front(), 2);
  tb.back() = 3;
  tb.publish();
  EXPECT_EQ(tb.front(), 2);  // until the reader acquires, it keeps its value
  EXPECT_TRUE(tb.acquire());
  EXPECT_EQ(tb.front(), 3);
}

TEST(SpscRing, OneThreadSeesTheProtocol) {
  SpscRing<int, 4> ring;
  EXPECT_EQ(ring.peek(), nullptr);
  for (int i = 1; i <= 4; ++i) {
    int* slot = ring.prepare();
    ASSERT_NE(slot, nullptr);
    *slot = i;
    ring.push();
  }
  EXPECT_EQ(ring.prepare(), nullptr);  // full: the producer drops
  for (int i = 1; i <= 2; ++i) {
    ASSERT_NE(ring.peek(), nullptr);
    EXPECT_EQ(*ring.peek(), i);  // oldest first
    ring.pop();
  }
  int* slot = ring.prepare();
  ASSERT_NE(slot, nullptr);  // room again, the indices wrap round the four slots
  *slot = 5;
  ring.push();
  std::vector<int> rest;
  while (const int* v = ring.peek()) {
    rest.push_back(*v);
    ring.pop();
  }
  EXPECT_EQ(rest, (std::vector<int>{3, 4, 5}));
}

TEST(SpscRing, TheConsumerSeesEveryValuePushedWholeAndInOrder) {
  // The producer pushes 200,000 values (all words its sequence number), dropping those that
  // find the ring full; the consumer drains as fast as it can. Each value arrives untorn, in
  // increasing order, and consumed + dropped = pushed. Under TSan a race is also a report.
  SpscRing<Payload, 64> ring;
  constexpr std::int64_t kValues = 200000;
  std::atomic<bool> done{false};
  std::int64_t dropped = 0;
  std::thread producer([&] {
    for (std::int64_t s = 1; s <= kValues; ++s) {
      Payload* p = ring.prepare();
      if (p == nullptr) {
        ++dropped;
        continue;
      }
      p->seq = s;
      for (std::int64_t& w : p->words) w = s;
      ring.push();
    }
    done.store(true);
  });
  std::int64_t last = 0, consumed = 0, torn = 0, backwards = 0;
  while (true) {
    const bool finished = done.load();
    while (const Payload* p = ring.peek()) {
      ++consumed;
      for (std::int64_t w : p->words) torn += w != p->seq ? 1 : 0;
      backwards += p->seq <= last ? 1 : 0;
      last = p->seq;
      ring.pop();
    }
    if (finished && ring.peek() == nullptr) break;
  }
  producer.join();
  std::printf("%lld pushed, %lld consumed, %lld dropped\n", static_cast<long long>(kValues),
              static_cast<long long>(consumed), static_cast<long long>(dropped));
  EXPECT_EQ(torn, 0);
  EXPECT_EQ(backwards, 0);
  EXPECT_EQ(consumed + dropped, kValues);
  EXPECT_GT(consumed, 0);
}

/// A paced flight: the feedback at 1 kHz on the wall clock in this thread, the plant a discrete
/// model; returns the statuses' counts and the final payload error.
struct PacedResult {
  int ok = 0, fallback = 0, failed = 0;
  double final_error_m = 0.0;
  std::vector<float> call_us;
};

template <class Hook>
PacedResult fly_paced(const Fixture& f, SlMpc& mpc, const PayloadReference& ref,
                      const VectorX& x0, int steps, Hook&& hook) {
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  EXPECT_TRUE(plant.reset(0.0, x0).ok());
  PacedResult r;
  r.call_us.reserve(static_cast<std::size_t>(steps));
  VectorU u;
  PayloadSample s;
  const WallClock::time_point start = WallClock::now();
  for (int k = 0; k < steps; ++k) {
    std::this_thread::sleep_until(start + std::chrono::microseconds(1000 * k));
    hook(k);
    const double t = k * 1e-3;
    const WallClock::time_point c0 = WallClock::now();
    const ControlStatus st = mpc.control(t, plant.state(), f.tr.x, u);
    r.call_us.push_back(
        static_cast<float>(std::chrono::duration<double, std::micro>(WallClock::now() - c0).count()));
    r.ok += st == ControlStatus::kOk || st == ControlStatus::kLimited ? 1 : 0;
    r.fallback += st == ControlStatus::kFallback ? 1 : 0;
    r.failed += st == ControlStatus::kFailed ? 1 : 0;
    EXPECT_TRUE(plant.advance(u, 1e-3).ok()) << t;
  }
  ref.sample(steps * 1e-3, s);
  r.final_error_m = std::sqrt(std::pow(plant.state()(x_pos(qi::kXP)) - s.position(0), 2) +
                              std::pow(plant.state()(x_pos(qi::kYP)) - s.position(1), 2) +
                              std::pow(plant.state()(x_pos(qi::kZP)) - s.position(2), 2));
  return r;
}

double quantile(std::vector<float> v, double q) {
  if (v.empty()) return 0.0;
  std::size_t i = static_cast<std::size_t>(q * static_cast<double>(v.size()));
  if (i >= v.size()) i = v.size() - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
  return static_cast<double>(v[i]);
}

/// A short horizon and no cold start: every replan is one real-time iteration of 20 knots, so
/// that plans keep arriving under the sanitizers on a busy 2-core machine (ASan: ~20x the
/// release replan time beside the other suites of ctest -j2).
MpcOptions threaded_options() {
  MpcOptions o;
  o.horizon = 20;
  o.execution = MpcExecution::kExternal;
  o.latency = 0.0;  // the measured estimate
  o.cold_start_iterations = 0;
  return o;
}

TEST(KnotWorker, EveryIndexIsRunOnceAndTheWorkerTakesPart) {
  // 2,000 runs of sizes 1..97 (chunks of 4, the last one short): each index of a run is
  // written exactly once, whichever thread claimed it. Then one run whose first chunk is held
  // until a chunk has run on another thread: the worker must take part (it is the only other
  // thread), within 10 s. (A CI run under TSan once failed here: the worker ran chunks 1-9
  // between the caller's claim of chunk 0 and its store of the holder; the other chunks now
  // wait for the holder.)
  KnotWorker worker;
  const ParallelFor pf = worker.parallel_for();
  std::vector<int> hits(97, 0);
  struct Arg {
    std::vector<int>* hits;
  } arg{&hits};
  for (int r = 0; r < 2000; ++r) {
    const int n = 1 + r % 97;
    std::fill(hits.begin(), hits.end(), 0);
    pf.run(pf.ctx, [](void* a, int b, int e) {
      auto* h = static_cast<Arg*>(a)->hits;
      for (int i = b; i < e; ++i) ++(*h)[static_cast<std::size_t>(i)];
    }, &arg, n);
    for (int i = 0; i < 97; ++i) ASSERT_EQ(hits[static_cast<std::size_t>(i)], i < n ? 1 : 0) << r;
  }
  struct Held {
    std::atomic<std::thread::id> holder{};
    std::atomic<bool> other_ran{false};
    std::atomic<bool> timed_out{false};
  } held;
  pf.run(pf.ctx, [](void* a, int b, int) {
    auto* h = static_cast<Held*>(a);
    if (b == 0) {
      h->holder.store(std::this_thread::get_id());
      const auto t0 = std::chrono::steady_clock::now();
      while (!h->other_ran.load()) {
        if (std::chrono::steady_clock::now() - t0 > std::chrono::seconds(10)) {
          h->timed_out.store(true);
          return;
        }
        std::this_thread::yield();
      }
    } else {
      // chunk 0 is claimed before any other (the counter hands them out in order), but its
      // holder is stored only once its task starts: wait for it, or a chunk run in between
      // (the worker can take all nine under TSan's slowdown) would not count
      const auto t0 = std::chrono::steady_clock::now();
      while (h->holder.load() == std::thread::id()) {
        if (std::chrono::steady_clock::now() - t0 > std::chrono::seconds(10)) return;
        std::this_thread::yield();
      }
      if (h->holder.load() != std::this_thread::get_id()) h->other_ran.store(true);
    }
  }, &held, 10 * KnotWorker::kChunk);
  EXPECT_FALSE(held.timed_out.load()) << "no chunk ran on a second thread";
  EXPECT_TRUE(held.other_ran.load());
  EXPECT_GT(worker.worker_chunks(), 0);
}

/// A test executor that always splits: the upper half of [0, n) on a thread of its own
/// (started per run), the lower half on the caller in reverse order.
struct SplitExecutor {
  long calls = 0;
  static void run(void* ctx, ParallelFor::Task task, void* arg, int n) {
    ++static_cast<SplitExecutor*>(ctx)->calls;
    const int h = n / 2;
    std::thread upper([=] { task(arg, h, n); });
    for (int i = h - 1; i >= 0; --i) task(arg, i, i + 1);
    upper.join();
  }
};

TEST(KnotWorker, TheMpcFliesBitForBitWithTheLinearisationOnTwoThreads) {
  // The same inline MPC (100 knots, a modelled 10 ms latency: no wall clock in the loop) flies
  // 0.6 s of the figure-eight from an offset three times: linearising on the caller alone, on
  // two threads with every pass split in halves (SplitExecutor: the other thread always takes
  // part), and with the KnotWorker. Every command, the plant's state, the solver's last cost
  // and its linearisation count agree exactly.
  Fixture f;
  const FigureEightReference fig8(FigureEightSpec{}, Vector3(0.0, 0.0, 1.0));  // the trim's payload
  MpcOptions o;
  o.latency = 0.01;
  auto one = f.make_mpc(fig8, o);
  auto split = f.make_mpc(fig8, o);
  auto pooled = f.make_mpc(fig8, o);
  SplitExecutor ex;
  split->solver().set_parallel_for(ParallelFor{&SplitExecutor::run, &ex});
  KnotWorker worker;
  pooled->solver().set_parallel_for(worker.parallel_for());
  DiscretePlant<SlungLoadDiscrete> p1(f.plant_model), p2(f.plant_model), p3(f.plant_model);
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.08;
  x0(x_pos(qi::kZP)) -= 0.05;
  ASSERT_TRUE(p1.reset(0.0, x0).ok());
  ASSERT_TRUE(p2.reset(0.0, x0).ok());
  ASSERT_TRUE(p3.reset(0.0, x0).ok());
  VectorU u1, u2, u3;
  for (int k = 0; k < 600; ++k) {
    const double t = k * 1e-3;
    const ControlStatus s1 = one->control(t, p1.state(), f.tr.x, u1);
    const ControlStatus s2 = split->control(t, p2.state(), f.tr.x, u2);
    const ControlStatus s3 = pooled->control(t, p3.state(), f.tr.x, u3);
    ASSERT_EQ(s1, s2) << t;
    ASSERT_EQ(s1, s3) << t;
    ASSERT_TRUE(u1 == u2) << "t " << t << ": " << (u1 - u2).cwiseAbs().maxCoeff();
    ASSERT_TRUE(u1 == u3) << "t " << t << ": " << (u1 - u3).cwiseAbs().maxCoeff();
    ASSERT_TRUE(p1.advance(u1, 1e-3).ok());
    ASSERT_TRUE(p2.advance(u2, 1e-3).ok());
    ASSERT_TRUE(p3.advance(u3, 1e-3).ok());
  }
  split->solver().set_parallel_for(ParallelFor{});
  pooled->solver().set_parallel_for(ParallelFor{});
  EXPECT_TRUE(p1.state() == p2.state());
  EXPECT_TRUE(p1.state() == p3.state());
  EXPECT_EQ(one->stats().replans, split->stats().replans);
  EXPECT_EQ(one->stats().failed_replans, 0);
  EXPECT_EQ(one->solver().stats().linearizations, split->solver().stats().linearizations);
  EXPECT_EQ(one->solver().stats().linearizations, pooled->solver().stats().linearizations);
  EXPECT_TRUE(one->solver().cost() == split->solver().cost());
  EXPECT_GE(ex.calls, one->stats().replans);  // every replan's pass went through the split
  std::printf("two-thread linearisation: %lld replans, %ld split passes, %ld chunks of %d knots "
              "on the KnotWorker\n",
              static_cast<long long>(one->stats().replans), ex.calls, worker.worker_chunks(),
              KnotWorker::kChunk);
}

TEST(MpcThreads, TheFeedbackFliesThePlansOfAReplannerBesideIt) {
  // Hover from a 5 cm offset for 1.5 s with the replanner on its own thread: plans arrive
  // and are flown (most calls kOk), the offset is taken out, and every replan is the
  // thread's (its count equals the MPC's: the feedback's calls ran none).
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  auto mpc = f.make_mpc(hover, threaded_options());
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.05;
  MpcReplanThread<SlMpc> replanner(*mpc);
  ASSERT_TRUE(replanner.start());
  EXPECT_FALSE(replanner.start());  // once
  const PacedResult r = fly_paced(f, *mpc, hover, x0, 1500, [](int) {});
  replanner.stop();
  const MpcStats& st = mpc->stats();
  std::printf("threaded hover: %lld replans (%lld failed, %lld late), %lld plans flown, "
              "latency median %.2f ms max %.2f ms, replan median %.2f ms; feedback call "
              "median %.1f us p99 %.1f us max %.1f us; %d ok, %d fallback; final error %.4f m\n",
              static_cast<long long>(st.replans), static_cast<long long>(st.failed_replans),
              static_cast<long long>(st.late_plans), static_cast<long long>(st.plans_received),
              1e3 * st.latency.quantile(0.5), 1e3 * st.latency.max,
              1e3 * st.replan_time.quantile(0.5), quantile(r.call_us, 0.5),
              quantile(r.call_us, 0.99), quantile(r.call_us, 1.0), r.ok, r.fallback,
              r.final_error_m);
  EXPECT_EQ(r.failed, 0);
  EXPECT_GE(st.replans, 10);
  EXPECT_GE(st.plans_received, 5);
  EXPECT_EQ(st.replans, replanner.replans());
  EXPECT_LE(st.plans_received, st.replans - st.failed_replans - st.late_plans);
  EXPECT_GT(r.ok, 500);
  EXPECT_LT(r.final_error_m, 0.02);
  EXPECT_EQ(st.requests, 150);
  // the measured estimate is never below two replan periods (mpc_replanner.hpp, the floor
  // that absorbs a stall longer than any before it), whatever this run's latencies were
  EXPECT_GE(st.latency_estimate_s, 2.0 * mpc->options().replan_period - 1e-9);
}

TEST(MpcThreads, AStarvedReplannerLeavesTheFallbackFlyingAndTheFirstPlanInTimeRecovers) {
  // 0 - 0.3 s: no replanner (starved): every call kFallback (the LQR), no plan.
  // 0.3 s: the replanner starts; by 1.0 s plans are flown again.
  // 1.0 s: it stops; the last plan covers 0.2 s more (20 knots of 10 ms), then the LQR again.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  auto mpc = f.make_mpc(hover, threaded_options());
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.05;
  MpcReplanThread<SlMpc> replanner(*mpc);
  bool had_plan_before_start = false;
  const PacedResult r = fly_paced(f, *mpc, hover, x0, 1800, [&](int k) {
    if (k == 300) {
      had_plan_before_start = mpc->has_plan();
      ASSERT_TRUE(replanner.start());
    }
    if (k == 1000) replanner.stop();
  });
  const MpcStats& st = mpc->stats();
  std::printf("starved: %lld replans, %lld plans flown, %lld observer gaps, %d ok, %d fallback, "
              "final error %.4f m\n",
              static_cast<long long>(st.replans), static_cast<long long>(st.plans_received),
              static_cast<long long>(st.observer_gaps), r.ok, r.fallback, r.final_error_m);
  EXPECT_FALSE(had_plan_before_start);
  // 300 calls with nobody consuming the observer's log of 64: the calls that did not fit are
  // a gap the observer restarted over
  EXPECT_GE(st.observer_gaps, 1);
  EXPECT_EQ(r.failed, 0);
  EXPECT_GE(st.plans_received, 1);  // it recovered
  // the starved 0.3 s and, after the last plan's end, the rest at least: fallback. The last
  // plan was requested by 1.0 s (at most a replan period after the stop's request), starts
  // its L later and covers 0.2 s: it ends by 1.2 s + L + 10 ms
  const int l_calls = static_cast<int>(std::ceil(st.latency_estimate_s / 1e-3 - 1e-9));
  EXPECT_GE(r.fallback, 300 + 600 - l_calls - 10);
  EXPECT_GT(r.ok, 100);
  EXPECT_LT(r.final_error_m, 0.05);  // the LQR holds it after the plans end
}

TEST(MpcThreads, RunClosedLoopPacedByTheClock) {
  // The library's runner with the pacer (real_time.hpp) and the replanner beside it: the same
  // flight a flight stack makes, through the observers; the metrics' step times are the
  // feedback's.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  auto mpc = f.make_mpc(hover, threaded_options());
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kYP)) -= 0.05;
  ClosedLoopOptions o;
  o.duration = 1.0;
  MetricsObserver metrics(0.5);
  RealTimePacer pacer;
  MpcReplanThread<SlMpc> replanner(*mpc);
  ASSERT_TRUE(replanner.start());
  const WallClock::time_point w0 = WallClock::now();
  const auto res = run_closed_loop(plant, *mpc, hover, f.tr.x, x0, f.tr.u, o, {&metrics, &pacer});
  const double wall = std::chrono::duration<double>(WallClock::now() - w0).count();
  replanner.stop();
  const ClosedLoopMetrics& m = metrics.metrics();
  std::printf("paced run: %.3f s of wall time for 1 s, %ld overruns; feedback median %.1f us "
              "p99 %.1f us max %.1f us; final rms %.4f m; %lld plans\n",
              wall, pacer.overruns(), m.step_time_us_median, m.step_time_us_p99,
              m.step_time_us_max, m.final_rms_error_m,
              static_cast<long long>(mpc->stats().plans_received));
  // the oracle: the same flight with the replans inline at zero latency, unpaced
  auto inline_mpc = f.make_mpc(hover, [] {
    MpcOptions io = threaded_options();
    io.execution = MpcExecution::kInline;
    return io;
  }());
  MetricsObserver m0(0.5);
  ASSERT_TRUE(run_closed_loop(plant, *inline_mpc, hover, f.tr.x, x0, f.tr.u, o, {&m0}).ok());
  std::printf("the same inline at zero latency: final rms %.4f m\n", m0.metrics().final_rms_error_m);
  ASSERT_TRUE(res.ok());
  EXPECT_GE(wall, 0.99);  // paced: not faster than the clock
  EXPECT_GE(mpc->stats().plans_received, 5);
  EXPECT_LT(m.final_rms_error_m, 1.5 * m0.metrics().final_rms_error_m + 0.005);
}
}  // namespace
