#!/usr/bin/env bash
# Functions of scripts/embedded.sh (sourced, runs nothing): build the bare-metal Cortex-M7
# firmware test (test/embedded) with the ARM cross toolchain, run it under QEMU (mps2-an500,
# semihosting, -icount shift=0 so instruction counts are exact), find forbidden symbols (heap,
# operator new/delete, exceptions) in the link, and measure the section sizes.
#   EMB_BUILD_DIR=...  build directory (default build/embedded)
#   EMB_CMAKE_ARGS=... extra configure arguments, e.g. -DSLUNGLOAD_FW_CONSTRAINTS=OFF
#   EMB_JOBS=N         parallel build jobs (default 1)
#   EMB_TIMEOUT=S      QEMU timeout in seconds (default 600)
# The functions return non-zero on failure and leave the caller's shell options alone.

EMB_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
EMB_BUILD_DIR="${EMB_BUILD_DIR:-$EMB_ROOT/build/embedded}"
EMB_JOBS="${EMB_JOBS:-1}"
EMB_TIMEOUT="${EMB_TIMEOUT:-600}"
EMB_ELF="$EMB_BUILD_DIR/slungload_firmware.elf"
EMB_OUTPUT="$EMB_BUILD_DIR/firmware_output.txt"

# Symbols that must not appear in the firmware, defined or undefined (heap, syscalls, exceptions).
EMB_FORBIDDEN_SYMBOLS=(malloc free realloc calloc _sbrk _sbrk_r _malloc_r _free_r
  _realloc_r _calloc_r memalign _memalign_r aligned_alloc posix_memalign
  __cxa_throw __cxa_allocate_exception __cxa_begin_catch __cxa_free_exception)
# Mangled-name prefixes: operator new / new[] / delete / delete[] with every overload
# (sized, nothrow, aligned): _Znwj _Znaj _ZdlPv _ZdlPvj _ZdaPv _ZnwjSt11align_val_t ...
EMB_FORBIDDEN_PREFIXES=(_Znw _Zna _Zdl _Zda)

emb_log() { echo "embedded: $*" >&2; }

emb_require_tools() {
  local t missing=0
  for t in cmake ninja arm-none-eabi-gcc arm-none-eabi-g++ arm-none-eabi-nm arm-none-eabi-size \
    qemu-system-arm timeout; do
    if ! command -v "$t" >/dev/null 2>&1; then
      emb_log "missing tool: $t"
      missing=1
    fi
  done
  return "$missing"
}

# emb_configure: cmake configure of test/embedded with the ARM toolchain file.
emb_configure() {
  # shellcheck disable=SC2086  # EMB_CMAKE_ARGS: words on purpose
  cmake -S "$EMB_ROOT/test/embedded" -B "$EMB_BUILD_DIR" \
    -DCMAKE_TOOLCHAIN_FILE="$EMB_ROOT/cmake/arm-none-eabi.cmake" \
    -G Ninja -DCMAKE_BUILD_TYPE=Release ${EMB_CMAKE_ARGS:-} >/dev/null
}

# emb_build: builds the firmware; prints the linker's memory usage. Sets EMB_BUILD_SECONDS.
emb_build() {
  local t0 t1
  t0=$(date +%s.%N)
  cmake --build "$EMB_BUILD_DIR" -j "$EMB_JOBS" || return
  t1=$(date +%s.%N)
  EMB_BUILD_SECONDS=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }')
  emb_log "build took ${EMB_BUILD_SECONDS} s"
}

# emb_run [elf [output]]: runs the firmware under QEMU, saves its output ($EMB_OUTPUT) and
# prints it without the trajectory rows.
# QEMU 7.2 writes semihosting output (SYS_WRITE0) to its stderr, so both streams are captured;
# the firmware's lines start with "result " or a row tag, QEMU's own messages do not.
# Returns the firmware's exit code (QEMU's exit status; 124 on timeout). Sets EMB_RUN_STATUS.
emb_run() {
  local elf="${1:-$EMB_ELF}"
  EMB_OUTPUT="${2:-$EMB_OUTPUT}"
  EMB_RUN_STATUS=0
  timeout "$EMB_TIMEOUT" qemu-system-arm -M mps2-an500 -nographic -semihosting \
    -icount shift=0 -kernel "$elf" </dev/null >"$EMB_OUTPUT" 2>&1 || EMB_RUN_STATUS=$?
  grep -v -E '^traj ' "$EMB_OUTPUT" || true  # the trajectory rows stay in the file
  if [ "$EMB_RUN_STATUS" -eq 124 ]; then
    emb_log "QEMU timed out after ${EMB_TIMEOUT} s"
  fi
  emb_log "firmware exit status: $EMB_RUN_STATUS"
  return "$EMB_RUN_STATUS"
}

# emb_forbidden_symbols [elf]: prints every forbidden symbol found by nm (defined or undefined).
emb_forbidden_symbols() {
  local -
  set -o pipefail
  local elf="${1:-$EMB_ELF}"
  arm-none-eabi-nm "$elf" | awk -v names="${EMB_FORBIDDEN_SYMBOLS[*]}" \
    -v prefixes="${EMB_FORBIDDEN_PREFIXES[*]}" '
    BEGIN { n = split(names, list, " "); for (i = 1; i <= n; i++) bad[list[i]] = 1
            np = split(prefixes, pre, " ") }
    { sym = $NF
      if (sym in bad) { print; next }
      for (i = 1; i <= np; i++) if (index(sym, pre[i]) == 1) { print; next } }'
}

# emb_check_symbols [elf]: fails (status 1) if any forbidden symbol is present.
emb_check_symbols() {
  local elf="${1:-$EMB_ELF}" found
  if [ ! -f "$elf" ]; then
    emb_log "no such ELF: $elf"
    return 1
  fi
  found="$(emb_forbidden_symbols "$elf")" || {
    emb_log "nm failed on $elf"
    return 1
  }
  if [ -n "$found" ]; then
    emb_log "FORBIDDEN symbols in $(basename "$elf") (heap / operator new/delete / exceptions):"
    echo "$found" >&2
    return 1
  fi
  emb_log "symbol check passed: no heap, operator new/delete or exception symbols"
}

# emb_sizes [elf]: prints the sections and a summary "text= data= bss= stack=" in bytes
# (text: everything in FLASH except .data's load image; bss excludes the fixed stack).
emb_sizes() {
  local elf="${1:-$EMB_ELF}"
  arm-none-eabi-size -B "$elf"
  arm-none-eabi-size -A "$elf" | awk '
    $1 == ".isr_vector" || $1 == ".text" || $1 == ".rodata" || $1 ~ /^\.ARM\.ex/ ||
    $1 ~ /_array$/ { text += $2 }
    $1 == ".data" { data += $2 }
    $1 == ".bss" { bss += $2 }
    $1 == ".stack" { stack += $2 }
    END { printf "text=%d data=%d bss=%d stack=%d flash=%d ram=%d\n",
                 text, data, bss, stack, text + data, data + bss + stack }'
}
