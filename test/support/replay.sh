# Sourced by the test_campaign_*.sh replay tests: each flies recorded campaign runs again by
# their run seeds (`campaign replay`, runs.csv run_seed) and judges the verdict line and the
# replay.json record. The caller sets test_name, bin (the campaign binary, an absolute path)
# and work (the work directory, emptied and entered here).
rm -rf "$work" && mkdir -p "$work" && cd "$work"
fail() { echo "$test_name: $*" >&2; exit 1; }
# replay RUN_SEED OUT_DIR [CONFIG]: the MPC's first 3 s; prints the verdict line. Only the
# ropes and the configuration are judged on 3 s: the success bound on the rms is the 15-s
# flight's.
replay() {
  "$bin" replay --run-seed "$1" --controllers mpc ${3:+--config "$3"} --duration 3 --quiet \
    --out "$2" 2>&1 | grep 'campaign replay: mpc' || true
}
