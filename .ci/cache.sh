# The CI build cache, sourced by .ci/run (and by the pipeline test that checks it):
# Cargo's target directory kept outside the clone, so that a fresh clone on a machine
# that ran CI before rebuilds only what changed.
#
# One slot per toolchain, lockfile and test command under $IDRAG_CI_CACHE (default
# ~/.cache/idrag-ci; "off" disables it), so that another toolchain or lock never
# reuses artifacts; a lock serialises runs that share the machine; any fault
# (unwritable, too little room, foreign contents, busy) falls back to ./target and
# says so on one line.
#
# Cargo decides freshness by modification times, and a fresh clone's files are all
# new. So the slot records the blob of every tracked file (`git ls-files -s`) once a
# build from them is complete; files whose blob is unchanged get an old time again (2001-01-01),
# and Cargo rebuilds exactly what changed. Without that record (first run, a build
# that failed, a dirty tree) every workspace crate is rebuilt and only the
# dependencies are reused, which is still correct.

cache_root=${IDRAG_CI_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/idrag-ci}
# Free space a slot needs: a cold build fills about 6 GB, a warm one adds little.
cache_cold_kb=${IDRAG_CI_CACHE_COLD_KB:-7000000}
cache_warm_kb=${IDRAG_CI_CACHE_WARM_KB:-1500000}
cache_slot=""

cache_say() { echo "ci: $*"; }

cache_fallback() {
  cache_say "build cache not used ($1); building in ./target"
  cache_slot=""
  unset CARGO_TARGET_DIR
}

# cache_open COMMAND...: picks the slot for this toolchain, lock and COMMAND, locks
# it and points CARGO_TARGET_DIR there, or falls back.
cache_open() {
  if [ "$cache_root" = off ]; then
    cache_fallback "IDRAG_CI_CACHE=off"
    return
  fi
  local material key slot
  material="$(rustc -vV 2>&1)
$(cargo -V 2>&1)
$(sha256sum Cargo.lock 2>&1 | cut -d' ' -f1)
$*"
  key=$(printf '%s' "$material" | sha256sum | cut -c1-16)
  slot=$cache_root/$key
  if ! mkdir -p "$slot/target" 2>/dev/null || ! { : >"$slot/.probe"; } 2>/dev/null; then
    cache_fallback "$cache_root is not writable"
    return
  fi
  rm -f "$slot/.probe"
  if [ -e "$slot/key" ] && [ "$(cat "$slot/key" 2>/dev/null)" != "$material" ]; then
    cache_fallback "$slot holds artifacts of another toolchain or lockfile"
    return
  fi
  local need_kb=$cache_cold_kb avail_kb
  [ -s "$slot/sources" ] && need_kb=$cache_warm_kb
  avail_kb=$(df -Pk "$slot" 2>/dev/null | awk 'NR == 2 { print $4 }')
  if [ "${avail_kb:-0}" -lt "$need_kb" ]; then
    cache_fallback "$cache_root has $((${avail_kb:-0} / 1024)) MB free, a build needs $((need_kb / 1024)) MB"
    return
  fi
  if ! command -v flock >/dev/null || ! { exec 9>"$slot/lock"; } 2>/dev/null; then
    cache_fallback "no lock for $slot"
    return
  fi
  if ! flock -w "${IDRAG_CI_CACHE_WAIT:-900}" 9; then
    cache_fallback "$slot is locked by another run"
    return
  fi
  printf '%s' "$material" >"$slot/key"
  local reused=0
  if [ -s "$slot/sources" ] && [ -z "$(git status --porcelain 2>/dev/null || echo dirty)" ]; then
    cache_restore_times "$slot"
    reused=$(tr -cd '\0' <"$slot/unchanged" | wc -c)
  fi
  rm -f "$slot/sources" "$slot/unchanged"
  # Slots of other toolchains and locks that no run has used for a week go.
  find "$cache_root" -mindepth 1 -maxdepth 1 -type d ! -path "$slot" -mtime +7 \
    -exec rm -rf {} + 2>/dev/null || true
  touch "$slot"
  cache_slot=$slot
  export CARGO_TARGET_DIR=$slot/target
  cache_say "build cache $slot ($reused of $(git ls-files 2>/dev/null | wc -l) files unchanged since its last build)"
}

# cache_restore_times SLOT: tracked files with the same mode and blob as in SLOT's
# last complete build, and directories in which no tracked path was added, removed or
# changed (a build script may watch a directory), get the old time.
cache_restore_times() {
  local slot=$1
  git ls-files -s -z | sort -z >"$slot/current"
  sort -z "$slot/sources" >"$slot/recorded"
  comm -z -12 "$slot/current" "$slot/recorded" | cut -z -f2- >"$slot/unchanged"
  xargs -0 -r touch -h -d @978307200 <"$slot/unchanged"
  # The folders above a path added, removed or changed (a line of either list alone;
  # comm puts a tab before the second list's) keep their new time.
  comm -z -3 "$slot/current" "$slot/recorded" | sed -z 's/^\t//' | cut -z -f2- |
    cache_folders >"$slot/moved"
  git ls-files -z | cache_folders | comm -z -23 - "$slot/moved" |
    xargs -0 -r touch -h -d @978307200
  rm -f "$slot/current" "$slot/recorded" "$slot/moved"
}

# cache_folders: the folders above the NUL-separated paths on stdin, sorted, once each.
cache_folders() {
  local path
  while IFS= read -r -d '' path; do
    while [[ $path == */* ]]; do
      path=${path%/*}
      printf '%s\0' "$path"
    done
  done | sort -zu
}

# cache_built: the build from this tree is complete; the next run may reuse it.
cache_built() {
  if [ -n "$cache_slot" ]; then
    git ls-files -s -z >"$cache_slot/sources.new" && mv "$cache_slot/sources.new" "$cache_slot/sources"
  fi
}

# cache_abandon: a build in the slot failed; the caller builds once more in ./target,
# and the slot goes if that build passes (cache_forget).
cache_abandon() {
  cache_bad=$cache_slot
  cache_fallback "the build in $cache_bad failed"
}
cache_forget() {
  [ -n "${cache_bad:-}" ] && rm -rf "$cache_bad"
  cache_bad=""
}
