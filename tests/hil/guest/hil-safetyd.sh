#!/bin/sh
# Guest-side checks of safetyd under systemd (the real unit, the real binary): hil-safetyd.sh CHECK.
# Each check prints what it saw and exits 0 only when the property holds. Run by hil-checks.sh (checks/daemon.checks).
set -u
U=safetyd
CONF=/etc/safetyd/robot.toml

prop() { systemctl show -p "$1" --value "$U"; }
main_pid() { prop MainPID; }
say() { echo "$*"; }
fail() { { echo "FAIL: $*"; systemctl status --no-pager -n 20 "$U" 2>&1 | sed 's/^/    /'; } >&2; exit 1; }
# The PID of the executed daemon, waiting up to 60 s for one: until READY=1 the unit may be between a start
# timeout and its restart. Before exec the main PID is systemd's set-up child "(safetyd)", still root; a PID of 0
# means none (and kill 0 would signal our own process group), so neither is ever returned.
running_pid() {
  hil-until 60 sh -c "p=\$(systemctl show -p MainPID --value $U); test \"\$p\" -gt 0 && test \"\$(cat /proc/\$p/comm)\" = safetyd" ||
    fail "safetyd is not running"
  main_pid
}

# Every property the issue names, read back from systemd (not from the unit file) while the service runs: the
# watchdog is only reported for an active service.
unit_properties() {
  running_pid >/dev/null
  # One systemctl call: it is slow under TCG.
  systemctl show -p Type -p NotifyAccess -p WatchdogUSec -p Restart -p User -p Group -p NoNewPrivileges \
    -p ProtectSystem -p DevicePolicy -p CapabilityBoundingSet "$U" >/tmp/unit.props
  cat /tmp/unit.props
  for kv in Type=notify NotifyAccess=main WatchdogUSec=2s Restart=always User=safetyd Group=safetyd \
            NoNewPrivileges=yes ProtectSystem=strict DevicePolicy=closed CapabilityBoundingSet=; do
    grep -qx "$kv" /tmp/unit.props || fail "expected $kv"
  done
}

# Starts the service without waiting for READY=1 and waits until systemd has executed /usr/bin/safetyd in its
# sandbox (before that, the main PID is systemd's own set-up child, "(safetyd)", still running as root).
start_no_wait() {
  systemctl start --no-block "$U" || fail "start failed"
  hil-until 120 sh -c "p=\$(systemctl show -p MainPID --value $U); test \"\$p\" -gt 0 && test \"\$(cat /proc/\$p/comm)\" = safetyd" ||
    fail "safetyd was not executed within 120 s"
  say "executed: pid $(main_pid), $(prop ActiveState)/$(prop SubState)"
}

# systemctl start returns for Type=notify only after READY=1 (or fails after TimeoutStartSec).
ready() {
  t0=$(cut -d. -f1 /proc/uptime)
  systemctl start "$U" || fail "start failed"
  [ "$(prop ActiveState)" = active ] || fail "not active after start"
  [ "$(prop SubState)" = running ] || fail "not running after start"
  say "active (READY=1 received) $(( $(cut -d. -f1 /proc/uptime) - t0 )) s after start; STATUS=$(prop StatusText)"
}

# The daemon's process: the service user, no effective or permitted capabilities, no new privileges.
unprivileged() {
  pid="$(running_pid)" || exit 1
  # One read of the status file: the process must not change between the fields.
  cat "/proc/$pid/status" >/tmp/daemon.status || fail "pid $pid vanished"
  field() { awk -v k="$1:" '$1 == k { print $2 }' /tmp/daemon.status; }
  uid="$(awk '/^Uid:/ { print $3 }' /tmp/daemon.status)"
  want="$(id -u safetyd)"
  say "pid $pid ($(field Name)) euid $uid (safetyd = $want)"
  [ "$(field Name)" = safetyd ] || fail "pid $pid is $(field Name), not the daemon"
  [ "$uid" = "$want" ] && [ "$uid" != 0 ] || fail "runs as uid $uid"
  for c in CapEff CapPrm CapAmb; do
    say "$c $(field "$c")"
    [ "$(field "$c")" = 0000000000000000 ] || fail "$c is $(field "$c")"
  done
  [ "$(field NoNewPrivs)" = 1 ] || fail "NoNewPrivs not set"
}

# For several watchdog periods the daemon keeps sending WATCHDOG=1: no restart, same process.
watchdog_fed() {
  pid="$(running_pid)" || exit 1; n0="$(prop NRestarts)"
  sleep 8
  say "after 8 s (4 watchdog periods): pid $(main_pid) (was $pid), restarts $(prop NRestarts) (was $n0)"
  [ "$(main_pid)" = "$pid" ] && [ "$(prop NRestarts)" = "$n0" ] && [ "$(prop ActiveState)" = active ] ||
    fail "the service restarted or stopped while it should be healthy"
  ! journalctl -b -u "$U" | grep -q 'Watchdog timeout' || fail "watchdog timeout in the journal"
}

# SIGKILL: systemd restarts it (Restart=always), and the new process reaches READY again.
sigkill_restart() {
  pid="$(running_pid)" || exit 1; n0="$(prop NRestarts)"
  [ -f /run/hil/armsim.jsonl ] && wc -l </run/hil/armsim.jsonl >/tmp/sigkill.mark  # for sigkill_arm_stopped
  kill -KILL "$pid" || fail "kill failed"
  hil-until 60 sh -c "test \"\$(systemctl show -p NRestarts --value $U)\" -gt $n0" || fail "no restart"
  hil-until 60 sh -c "test \"\$(systemctl show -p ActiveState --value $U)\" = active" || fail "not active again"
  say "pid $pid killed; new pid $(main_pid), restarts $(prop NRestarts), $(prop ActiveState)"
  [ "$(main_pid)" != "$pid" ] || fail "same pid"
}

# A corrupt configuration at reload is rejected and the running one stays (same process, still active).
reload_corrupt_config() {
  pid="$(running_pid)" || exit 1
  cp "$CONF" /tmp/robot.toml.good
  printf '\n[timing]\nsct_ms = "fast"\n' >>"$CONF"
  since="$(date +%s)"
  systemctl reload "$U" || true
  hil-until 30 sh -c "journalctl -u $U --since @$since | grep -q 'reload rejected'" || {
    cp /tmp/robot.toml.good "$CONF"; fail "no 'reload rejected' in the journal"; }
  journalctl -u "$U" --since "@$since" --no-pager | grep 'reload rejected' | tail -n 2
  cp /tmp/robot.toml.good "$CONF"
  sleep 2
  [ "$(main_pid)" = "$pid" ] && [ "$(prop ActiveState)" = active ] || fail "the daemon did not keep running"
}

# SIGTERM (systemctl stop) ends the running daemon cleanly: the process exits with status 0 after logging the
# signal. (The unit's Result may read "timeout" meanwhile: this build never sends READY=1, so the start job
# times out every TimeoutStartSec; that is the start job's result, not the process's.)
clean_stop() {
  pid="$(running_pid)" || exit 1
  since="$(date +%s)"
  systemctl stop "$U"
  say "after stop: $(prop ActiveState)/$(prop SubState), main code $(prop ExecMainCode) status $(prop ExecMainStatus)"
  [ "$(prop ActiveState)" != active ] || fail "still active"
  journalctl -b -u "$U" --since "@$since" --no-pager | grep -E "safetyd\[$pid\]: (stopped|decision forced)" ||
    fail "pid $pid did not log its SIGTERM stop"
  [ "$(prop ExecMainStatus)" = 0 ] || fail "exit status $(prop ExecMainStatus)"
}

# The arm simulator alone on vcan0, over the real SocketCAN transport: it publishes arm status, and with no
# monitor on the bus its link never becomes healthy, so the arm never leaves the stopped state (fail closed).
armsim_alone() {
  tl=/tmp/armsim-alone.jsonl
  safety-armsim --iface vcan0 --timeline "$tl" --duration 4 --no-config-check >/tmp/armsim-alone.out 2>&1 &
  a=$!
  frames="$(timeout 20 candump -n 10 vcan0 2>&1)"
  wait "$a"; rc=$?
  echo "$frames" | head -n 4
  [ "$rc" = 0 ] || { cat /tmp/armsim-alone.out; fail "safety-armsim exited with $rc"; }
  grep -E '"event":"(arm_state|link_ok|link_lost|command|end)"' "$tl"
  n="$(echo "$frames" | grep -cE ' 11[1-9A] ')"
  [ "$n" -ge 10 ] || fail "only $n arm-status frames seen on vcan0"
  grep -q '"event":"end"' "$tl" || fail "no end event"
  ! grep -q '"event":"command"' "$tl" || fail "a command was accepted with no monitor on the bus"
  ! grep -qE '"state":"(RUNNING|SLOWED)"' "$tl" || fail "the arm moved with no monitor on the bus"
  grep -q '"event":"arm_state","state":"STOPPED"\|"state":"STOPPED"' "$tl" || fail "the arm never reported STOPPED"
}

# ----------------------------------------------------------------------------------------------------------------
# safetyd <-> safety-armsim over vcan0. safety-armsim is the arm controller (hil-armsim.service); its timeline
# (JSON lines, "t" = seconds since it started) is what the arm accepted and did. Checks mark the timeline's length
# before they act and read only what came after.
TL=/run/hil/armsim.jsonl
tl_mark() { if [ -f "$TL" ]; then wc -l <"$TL"; else echo 0; fi; }
tl_since() { tail -n +"$(( $1 + 1 ))" "$TL"; }
# The first timeline line after mark $1 matching ERE $2 (empty if none).
tl_first() { tl_since "$1" | grep -m1 -E "$2"; }
tl_wait() { hil-until "$3" sh -c "tail -n +$(( $1 + 1 )) $TL | grep -q -E '$2'"; }
# A numeric field of one JSON line on stdin.
jnum() { sed -n "s/.*\"$1\":\(-\{0,1\}[0-9.]*\).*/\1/p"; }
# The line number (in the whole timeline) of the first match of $2 after mark $1.
tl_line() { n="$(tl_since "$1" | grep -n -m1 -E "$2" | cut -d: -f1)"; [ -n "$n" ] && echo $(( $1 + n )); }
STOPPED='"event":"arm_state","state":"STOPPED"'
arm_state_now() { grep '"event":"arm_state"' "$TL" | tail -n 1 | sed -n 's/.*"state":"\([A-Z]*\)".*/\1/p'; }
# Seconds (3 decimals) between two timeline lines' "t".
dt() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", b - a }'; }
# Releases the daemon's latched fault (safetyctl reset, as an operator in the reset group) once it can be released.
reset_daemon() {
  hil-until "${1:-30}" sh -c 'safetyctl reset >/tmp/reset.out 2>&1 || grep -qi "not.needed" /tmp/reset.out' ||
    { cat /tmp/reset.out; fail "reset refused for ${1:-30} s"; }
  say "reset: $(cat /tmp/reset.out)"
}
# Waits until the arm runs again (the daemon commands RUN and the arm follows). A FAULT the daemon latched meanwhile
# is reset as an operator would (safetyctl reset), and said so: under TCG a step can stall longer than the arm-status
# timeout when the host is loaded, and the daemon then latches a fault (fail closed, as it must).
wait_arm_running() { try_arm_running "${1:-60}" || fail "the arm is not RUNNING within ${1:-60} s (state $(arm_state_now))"; }
try_arm_running() {
  end=$(( $(cut -d. -f1 /proc/uptime) + ${1:-60} ))
  until [ "$(arm_state_now)" = RUNNING ]; do
    [ "$(cut -d. -f1 /proc/uptime)" -lt "$end" ] || return 1
    if safetyctl reset >/tmp/reset.out 2>&1; then
      say "operator reset accepted; latched before: $(journalctl -u "$U" -n 200 --no-pager | grep -o 'transition state=FAULT cause=[^ ]*' | tail -n 1)"
      echo x >>/tmp/hil-resets
    fi
    sleep 2
  done
}

# Runs "$@" (a background job's PID in $1 stays alive) while keeping the daemon out of latched faults as an operator
# would: every 2 s a reset (refused while a fault is still active, so it never hides one). Under TCG on a loaded host
# single steps miss the processing deadline and the daemon latches deadline-missed (fail closed) while a row waits
# for its own event; each accepted reset is said. Returns the job's status.
reset_while() {
  while kill -0 "$1" 2>/dev/null; do
    if safetyctl reset >/tmp/reset-bg.out 2>&1; then say "operator reset accepted (waiting)"; fi
    sleep 2
  done
  wait "$1"
}

# The arm controller: commissioned with the monitor's config checksum (the 32-bit fold safetyd puts in
# SafetyConfig: checksum ^ checksum >> 32 of the fnv1a64 that safetyd --check-config prints).
# $1: extra safety-armsim options (fault injections).
armsim_start() {
  out="$(safetyd --check-config "$CONF")" || { echo "$out"; fail "safetyd --check-config failed"; }
  c64="$(echo "$out" | awk '$1 == "checksum" && $2 == "fnv1a64" { print $3 }')"
  [ -n "$c64" ] || fail "no checksum in --check-config output"
  c32="$(bash -c "printf '0x%08x' \$(( ($c64 ^ ($c64 >> 32)) & 0xFFFFFFFF ))")"
  mkdir -p /run/hil
  printf 'HIL_CHECKSUM=%s\nHIL_ARMSIM_EXTRA=%s\n' "$c32" "${1:-}" >/run/hil/armsim.env
  # A fresh timeline: marks taken after this count from its start, never from the previous process's lines.
  systemctl stop hil-armsim.service 2>/dev/null
  rm -f "$TL"
  systemctl start hil-armsim.service || fail "hil-armsim.service did not start"
  hil-until 30 grep -q '"event":"socketcan"' "$TL" || fail "safety-armsim did not open vcan0"
  say "safety-armsim on vcan0, config checksum $c32 (fnv1a64 $c64) ${1:-}"
}

# A row that edits the daemon's configuration changes its config checksum, and the arm controller, commissioned with
# the old one, rightly refuses every command of the restarted daemon (config_mismatch: the arm stays STOPPED). As on
# a real cell, a configuration change means commissioning the arm controller again: the new checksum, then the
# daemon's restart. The restart interlock engages at the daemon's start; wait_arm_running resets it as an operator
# would if it does not release itself. Sets RESTART_MARK, the timeline's length before the restart.
recommission_and_restart() {
  armsim_start "${1:-}"
  RESTART_MARK="$(tl_mark)"
  systemctl restart "$U" || fail "restart failed"
}
# Puts the daemon on scene $1 (in /etc/safetyd): the config names it, so the arm is commissioned again ($2: extra
# safety-armsim options) and the daemon restarted; the scene's clock starts with the new process.
use_scene() {
  sed -i "s/^scenario = .*/scenario = \"$1\"/" "$CONF"
  grep -q "^scenario = \"$1\"\$" "$CONF" || fail "config edit did not apply"
  recommission_and_restart "${2:-}"
}
# The HIL scene without its person (they would come 400 s after the daemon's start): for rows that need the arm
# running for minutes.
empty_scene() {
  sed -e 's/^start_s = 400.0$/start_s = 5000.0/' -e 's/^duration_s = 600$/duration_s = 3600/' \
    /etc/safetyd/hil_walk_in_stop.toml >/etc/safetyd/hil_empty.toml
  [ "$(grep -c -e '^start_s = 5000.0$' -e '^duration_s = 3600$' /etc/safetyd/hil_empty.toml)" = 2 ] ||
    fail "empty scene edit did not apply"
}

# One attempt of a timed scene event: the daemon (re)started on scene $1 ($USE_SCENE_DONE: already started once),
# the arm RUNNING within $2 s (before the event), then a STOP/FAULT command with a cause matching $3 (ERE on the
# timeline's "cause":N,) accepted before the scene's clock reaches $4 s (the event's end plus the detection time:
# waiting longer cannot show the event any more, so a missed one fails the attempt at once instead of after a fixed
# wait). Returns 1 if the daemon was not running when the event came (it had
# latched another fault before, fail closed, as TCG stalls on a loaded host make it do): the caller may try again
# with a fresh start. Sets EV_MARK (the RUN line), EV_CMD (the command line), EV_STOP_FROM (the line of the first
# stop after the last RUN/SLOW), EV_EXEC_US (the daemon's exec time).
scene_event_attempt() {
  if [ -z "${USE_SCENE_DONE:-}" ]; then
    use_scene "$1"; USE_SCENE_DONE=1; m="$RESTART_MARK"
  else
    m="$(tl_mark)"; systemctl restart "$U" || fail "restart failed"
  fi
  EV_EXEC_US="$(prop ExecMainStartTimestampMonotonic)"
  try_arm_running "$2" || { say "attempt: the arm was not RUNNING within $2 s (daemon: $(prop StatusText))"; return 1; }
  EV_MARK="$(tl_line "$m" '"event":"command","cmd":"RUN"')"
  [ -n "$EV_MARK" ] || { say "attempt: no RUN accepted after the restart"; return 1; }
  # Seconds left until scene time $4 (the scene's clock origin from the daemon's start-up line; /proc/uptime is the
  # same clock in the guest); at least 10 s, and from the exec time if the line is missing.
  o="$(scene_origin)"; [ -n "$o" ] || o="$(awk -v e="$EV_EXEC_US" 'BEGIN { printf "%.3f", e / 1e6 }')"
  left="$(awk -v o="$o" -v e="$4" -v u="$(cut -d' ' -f1 /proc/uptime)" 'BEGIN { l = int(o + e - u) + 1; print (l < 10 ? 10 : l) }')"
  tl_wait "$EV_MARK" "\"event\":\"command\",\"cmd\":\"(STOP|FAULT)\".*\"cause\":($3)," "$left" &
  if ! reset_while $!; then
    say "attempt: no STOP/FAULT with cause $3; commands since RUN:"; tl_since "$EV_MARK" | grep '"event":"command"' | tail -n 4
    return 1
  fi
  EV_CMD="$(tl_first "$EV_MARK" "\"event\":\"command\",\"cmd\":\"(STOP|FAULT)\".*\"cause\":($3),")"
  # Evidence only if the arm was running when the event came: the stop that ended the last RUN/SLOW before this
  # command began at most 5 s before it (a step blocked by the event may first give a stale-decision STOP); a stop
  # earlier than that was another fault, before the event.
  ev_line="$(tl_line "$EV_MARK" "\"event\":\"command\",\"cmd\":\"(STOP|FAULT)\".*\"cause\":($3),")"
  sed -n "${EV_MARK},${ev_line}p" "$TL" | grep '"event":"command"' >/tmp/ev.cmds
  chain="$(awk '/"cmd":"(RUN|SLOW)"/ { first = "" ; next } first == "" { first = $0 } END { print first }' /tmp/ev.cmds)"
  gap="$(dt "$(echo "$chain" | jnum t)" "$(echo "$EV_CMD" | jnum t)")"
  if ! awk -v g="$gap" 'BEGIN { exit !(g <= 5.0) }'; then
    say "attempt: the daemon had stopped $gap s before the event, for another cause: $chain"
    return 1
  fi
  [ "$chain" = "$EV_CMD" ] || say "stopped from RUN by: $chain; $gap s later: $EV_CMD"
  # The line of that first stop: the arm's standstill is looked for from there, since with a chain it may have
  # stopped before the row's own cause arrived (no RUN/SLOW lies between them, so it cannot have moved again).
  EV_STOP_FROM="$(awk -v a="$EV_MARK" -v b="$ev_line" 'NR >= a && NR <= b && /"event":"command"/ {
    if ($0 ~ /"cmd":"(RUN|SLOW)"/) f = 0; else if (!f) f = NR } END { print f }' "$TL")"
}
# The running daemon's scene clock origin (monotonic s, from its start-up line; empty if not logged yet).
scene_origin() {
  journalctl -u "$U" _PID="$(main_pid)" --no-pager | sed -n 's/.*scene clock origin at monotonic \([0-9.]*\) s.*/\1/p' | tail -n 1
}
# Up to 3 attempts of scene_event_attempt (same arguments); fails the row if none shows the event.
scene_event() {
  USE_SCENE_DONE=""
  for a in 1 2 3; do
    scene_event_attempt "$@" && { say "event seen on attempt $a"; return 0; }
  done
  fail "3 attempts, none showed a STOP/FAULT with cause $3 from RUN"
}

# safetyd's commands reach the arm: RUN accepted (validated group: counter, CRC, inverted copy, data ID, config
# checksum), the arm runs at the commanded speed.
can_run_accepted() {
  id -nG root | grep -qw safetyd-operators || usermod -aG safetyd-operators root || fail "cannot make root an operator"
  wait_arm_running 90
  tl_wait 0 '"event":"command","cmd":"RUN"' 5 || {
    grep -E '"event":"(command|link_error|link_ok|link_lost)"' "$TL" | tail -n 10; fail "safety-armsim accepted no RUN"; }
  tl_first 0 '"event":"command"'
  tl_first 0 '"event":"command","cmd":"RUN"'
  tl_wait 0 '"event":"arm_state","state":"RUNNING"' 30 || fail "the arm never ran"
  tl_first 0 '"event":"arm_state","state":"RUNNING"'
  grep -q '"event":"link_ok"' "$TL" || fail "no link_ok"
}

# A protective entry in the scenario replay: a person walks in (the guest scene with the person 50 s after the
# daemon's start). The daemon commands STOP (cause 2, protective field), safety-armsim accepts it, and the arm is at
# standstill before the person reaches the point of their closest approach: the scene's truth (its waypoints and
# speeds), on the earliest clock the scene can have started on (systemd's exec time of the daemon), against the
# arm controller's own standstill time (its timeline's t plus its monotonic clock at t = 0).
can_protective_stop() {
  scene=/etc/safetyd/hil_walk_in_now.toml
  sed 's/^start_s = 400.0$/start_s = 50.0/' /etc/safetyd/hil_walk_in_stop.toml >"$scene"
  grep -q '^start_s = 50.0$' "$scene" || fail "scene edit did not apply"
  # Walking time from the door to the waypoint where the person waits (the closest one), segment by segment.
  reach="$(awk '/^ *\[\[person\.waypoint\]\]/ { n++; next }
    n > 0 && $1 == "x_m" { x[n] = $3 } n > 0 && $1 == "y_m" { y[n] = $3 }
    n > 0 && $1 == "speed_mps" { v[n] = $3 } n > 0 && $1 == "wait_s" { w[n] = 1 }
    END { t = 0; for (i = 2; i <= n; i++) { t += sqrt((x[i]-x[i-1])^2 + (y[i]-y[i-1])^2) / v[i]; if (w[i]) { printf "%.3f", t; exit } } }' "$scene")"
  [ -n "$reach" ] || fail "cannot read the person's path from the scene"
  scene_event hil_walk_in_now.toml 50 2 75  # RUN before the person enters (50 s after the start)
  exec_us="$EV_EXEC_US"; stop="$EV_CMD"
  say "daemon started (exec at monotonic $exec_us us); the person enters 50 s after its start and is closest $reach s later"
  tl_first "$EV_MARK" '"event":"command","cmd":"SLOW"' || true
  echo "$stop"
  m3="$EV_STOP_FROM"  # the arm's standstill from the first stop of the chain on
  tl_wait "$m3" "$STOPPED" 10 || fail "the arm did not stop"
  st="$(tl_first "$m3" "$STOPPED")"
  echo "$st"
  tl_first "$m3" '"event":"stop_end"' || true
  clock0="$(head -n 1 "$TL" | jnum clock_s)"
  [ -n "$clock0" ] || fail "no clock_s in the timeline's start event"
  # The scene's own clock origin (frame n is due at origin + n / fps), from the daemon's start-up line; the
  # person enters at origin + 50 s. (systemd's exec time is an earlier bound, and under TCG the start-up before
  # the scene's clock begins takes seconds, so it would charge the start-up to the stop.)
  origin="$(journalctl -u "$U" _PID="$(main_pid)" --no-pager | sed -n 's/.*scene clock origin at monotonic \([0-9.]*\) s.*/\1/p' | tail -n 1)"
  [ -n "$origin" ] || fail "no scene clock origin in the daemon's start-up line"
  awk -v o="$origin" -v e="$exec_us" -v r="$reach" -v c="$clock0" -v ts="$(echo "$st" | jnum t)" -v tc="$(echo "$stop" | jnum t)" \
      -v d="$(echo "$stop" | jnum min_distance_mm)" 'BEGIN {
    entry = o + 50; closest = entry + r; still = c + ts;
    printf "scene clock origin %.3f s monotonic (%.2f s after exec); STOP accepted %.2f s and arm at standstill %.2f s after the entry; the person is closest %.2f s after it: margin %.2f s (reported distance lower bound %.2f m)\n", o, o - e / 1e6, c + tc - entry, still - entry, r, closest - still, d / 1000;
    exit !(still < closest) }' || fail "the arm was not at standstill before the person's closest approach"
}

# Latency on the bus from a frame's arrival to safetyd's STOP frame: the arm controller reports a fault of its own
# (--arm-fault internal_fault, twelve 3 s windows 15 s apart, on the empty scene); the daemon must answer it with
# FAULT/STOP. hil_probe
# stop-latency measures the kernel RX stamp of the first ArmState frame saying FAULT to that of the first STOP/FAULT
# command frame (one socket, one clock), only when the daemon had commanded motion for a second before. Five
# samples, each ending with the arm STOPPED and an operator reset. The daemon reads the bus once per pipeline step
# (one camera pair, 1 s at the HIL's 1 fps), so the latency is up to a frame period plus the step; and TCG emulates
# every instruction: this is many times the robot's latency.
can_stop_latency() {
  id -nG root | grep -qw safetyd-operators || usermod -aG safetyd-operators root ||
    fail "cannot make root an operator"
  w=""
  # A window every 15 s from 40 s (after the daemon's restart and first RUN): a sample needs the fault (3 s), the
  # reset and RUN again for 1 s; a window that finds the arm not running is skipped by hil_probe, and the next one
  # comes 15 s later (it was 30 s: half the row's time was waiting). Twelve windows for five samples.
  for t in 40 55 70 85 100 115 130 145 160 175 190 205; do w="$w --arm-fault internal_fault@$t+3"; done
  empty_scene
  use_scene hil_empty.toml "$w"
  : >/tmp/lat.out
  i=0
  while [ $i -lt 5 ]; do
    i=$((i + 1))
    wait_arm_running 60
    m="$(tl_mark)"
    hil_probe stop-latency vcan0 0x101 0x111 >>/tmp/lat.out 2>&1 &
    reset_while $! || { cat /tmp/lat.out; fail "sample $i"; }
    tail -n 1 /tmp/lat.out
    tl_wait "$m" '"event":"arm_state","state":"FAULT"' 10 || fail "safety-armsim did not report its fault (sample $i)"
    tl_wait "$m" '"event":"command","cmd":"(STOP|FAULT)"' 10 || fail "safety-armsim accepted no STOP/FAULT (sample $i)"
    tl_wait "$m" "$STOPPED" 20 || fail "the arm did not end STOPPED after sample $i"
    reset_daemon 30
  done
  sed -n 's/.* frame 0x[0-9a-f]* \([0-9]*\) us$/\1/p' /tmp/lat.out | sort -n >/tmp/lat.sorted
  [ "$(wc -l </tmp/lat.sorted)" = 5 ] || fail "expected 5 samples"
  say "arm FAULT report -> STOP/FAULT frame on vcan0 (kernel RX stamps, QEMU/TCG, 1 fps): median $(sed -n 3p /tmp/lat.sorted) us, max $(sed -n 5p /tmp/lat.sorted) us, all: $(tr '\n' ' ' </tmp/lat.sorted)"
}

# vcan0 taken down: nothing reaches the arm, which loses the link (the socket reports the interface down at once;
# its SCT supervision would catch it otherwise) and is STOPPED; safetyd
# can neither send nor hear the arm: it is at STOP/FAULT. Back up, the arm stays stopped (no reset given).
can_vcan_down() {
  # A TCG stall of the daemon's output thread can outlast the SCT for a moment: wait for a healthy link first.
  hil-until 30 sh -c "grep -E '\"event\":\"link_(ok|lost)\"' $TL | tail -n 1 | grep -q link_ok" ||
    fail "the CAN link is not healthy before"
  m="$(tl_mark)"
  ip link set vcan0 down
  tl_wait "$m" '"event":"link_lost"' 10 || { ip link set vcan0 up; fail "safety-armsim did not lose the link"; }
  lost="$(tl_first "$m" '"event":"link_lost"')"; echo "$lost"
  tl_first "$m" '"event":"stop_begin"' || true
  # Either the interface's error (ENETDOWN on the socket: "transport", at once) or, failing that, the SCT.
  echo "$lost" | grep -qE '"last_error":"(transport|sct_timeout)"' || {
    ip link set vcan0 up; fail "the link loss is neither a transport error nor an SCT timeout"; }
  hil-until 10 sh -c "grep '\"event\":\"arm_state\"' $TL | tail -n 1 | grep -q STOPPED" || {
    ip link set vcan0 up; fail "the arm is $(arm_state_now)"; }
  hil-until 20 sh -c "systemctl show -p StatusText --value $U | grep -qE '^(STOP|FAULT)'" || {
    ip link set vcan0 up; fail "the daemon is not at STOP/FAULT"; }
  say "daemon: $(prop StatusText)"
  ip link set vcan0 up
  sleep 3
  [ "$(arm_state_now)" = STOPPED ] || fail "the arm moved again without a reset"
  say "vcan0 up again; arm $(arm_state_now)"
}

# A fault injected into safety-armsim's status frames toward the daemon for 2.5 s (--inject KIND@20+2.5[:DELAY_MS]
# on a fresh start of the arm controller): longer than the daemon's arm_status_timeout (1000 ms in the TCG-scaled
# HIL config; delayed frames are held 1500 ms), so no valid status group reaches the monitor for longer than it may
# wait (a single bad frame is only discarded: the black
# channel reacts to the absence of valid data, not to one error). The daemon commands STOP/FAULT, the arm accepts
# it and stops.
can_inject() {
  spec="$1"; kind="${1%%@*}"
  for a in 1 2 3; do
    armsim_start "--inject $spec"
    reset_daemon 60  # the restart of the arm controller was itself an arm-status timeout
    wait_arm_running 60
    since="$(date +%s)"
    # Until the injection the daemon is kept out of latched faults (reset_while); from it on, nobody resets.
    hil-until 60 sh -c "grep -q '\"event\":\"inject\"' $TL" &
    reset_while $! || fail "no injection happened"
    inj="$(tl_first 0 '"event":"inject"')"; echo "$inj"
    m="$(tl_line 0 '"event":"inject"')"
    # The fault must meet a running arm, or there is no STOP to see: otherwise the attempt is repeated.
    before="$(head -n "$m" "$TL" | grep '"event":"arm_state"' | tail -n 1)"
    echo "$before" | grep -q '"state":"RUNNING"' && break
    say "attempt $a: the arm was not RUNNING when the fault was injected ($before)"
    [ "$a" = 3 ] && fail "3 attempts, the arm was never RUNNING at the injection"
  done
  tl_wait "$m" '"event":"command","cmd":"(STOP|FAULT)"' 10 || {
    journalctl -u "$U" --since "@$since" --no-pager | tail -n 5; fail "the daemon did not command STOP after $kind"; }
  cmd="$(tl_first "$m" '"event":"command","cmd":"(STOP|FAULT)"')"; echo "$cmd"
  tl_wait "$m" "$STOPPED" 10 || fail "the arm did not stop"
  st="$(tl_first "$m" "$STOPPED")"; echo "$st"
  say "$kind injected -> STOP command accepted $(dt "$(echo "$inj" | jnum t)" "$(echo "$cmd" | jnum t)") s later, arm stopped $(dt "$(echo "$inj" | jnum t)" "$(echo "$st" | jnum t)") s after the injection"
  journalctl -u "$U" --since "@$since" --no-pager | grep -E 'state=(FAULT|STOP)' | head -n 1
}

# A corrupt calibration at start: the configuration names calibration files and both are corrupt. The daemon must
# refuse to start (no READY=1), and the arm, which never gets a RUN, stays STOPPED.
corrupt_calibration() {
  systemctl stop "$U" 2>/dev/null
  # A calibration cut short after its header (a truncated write): the camera matrix and distortion are missing.
  printf '%%YAML:1.0\n---\nmodel: equidistant\nimage_width: 160\nimage_height: 120\n' >/etc/safetyd/hil-cam0.yaml
  cp /etc/safetyd/hil-cam0.yaml /etc/safetyd/hil-cam1.yaml
  sed -i 's|^name = "cam\([01]\)"$|&\ncalibration = "/etc/safetyd/hil-cam\1.yaml"|' "$CONF"
  [ "$(grep -c '^calibration = "/etc/safetyd/hil-cam' "$CONF")" = 2 ] || fail "config edit did not apply"
  m="$(tl_mark)"; since="$(date +%s)"
  if systemctl start "$U"; then fail "the daemon started (READY=1) with a corrupt calibration"; fi
  say "systemctl start failed: $(prop ActiveState)/$(prop SubState), result $(prop Result)"
  journalctl -u "$U" --since "@$since" --no-pager | grep -i 'calibration' | head -n 2
  journalctl -u "$U" --since "@$since" --no-pager | grep -qi 'calibration' || fail "no calibration error in the journal"
  sleep 3
  ! tl_since "$m" | grep -qE '"event":"command","cmd":"(RUN|SLOW)"' || fail "the arm was commanded to move"
  [ "$(arm_state_now)" = STOPPED ] || fail "the arm is $(arm_state_now)"
  say "arm: $(arm_state_now); commands accepted since the start attempt: $(tl_since "$m" | grep -c '"event":"command"')"
  systemctl stop "$U" 2>/dev/null || true
}

# After sigkill_restart: the arm controller lost the killed daemon's commands by its own SCT supervision, the arm is
# STOPPED (stopped then, or standing already),
# and the first command it accepted afterwards was the new process's STOP (start-up or restart interlock), not a RUN: the arm
# stayed stopped until the new daemon had its own complete evidence.
sigkill_arm_stopped() {
  [ -f /tmp/sigkill.mark ] || fail "sigkill_restart did not run"
  m="$(cat /tmp/sigkill.mark)"
  tl_wait "$m" '"event":"link_lost"' 10 || fail "safety-armsim did not lose the link"
  lost="$(tl_first "$m" '"event":"link_lost"')"; echo "$lost"
  echo "$lost" | grep -q '"last_error":"sct_timeout"' || fail "not an SCT timeout"
  tl_first "$m" '"event":"stop_begin"' || true
  # Stopped by the SCT if it was moving (a STOPPED state after the loss), or standing already when the daemon died.
  # Not "still stopped now": the HIL config allows automatic restart, so the restarted daemon may command RUN again
  # once its restart clear time has passed (docs/hil.md; a latched restart after an abnormal exit is not built).
  before="$(head -n "$m" "$TL" | grep '"event":"arm_state"' | tail -n 1)"
  if ! tl_wait "$m" "$STOPPED" 10; then
    echo "$before" | grep -q STOPPED || fail "the arm did not stop after the kill (state before it: $before)"
    say "the arm was already STOPPED when the daemon was killed"
  fi
  first="$(tl_first "$m" '"event":"command"')"; echo "$first"
  # The new process starts at STOP (start-up, then the restart interlock's clear time); the timeline logs a command
  # only when it differs from the last one, so its first entry may be either.
  echo "$first" | grep -qE '"cmd":"(STOP|FAULT)","speed":0,' || fail "the first command after the kill lets the arm move"
}

# Camera faults from the scene (camera_fault tables: the in-process simulator renders them): camera 1 frozen, or
# camera 0 covered, 40-50 s after the daemon's start, each on its own scene. Each ends in FAULT with the camera's cause at the arm and
# the arm STOPPED; the fault stays latched until a reset after the camera recovered.
camera_frozen() {
  cp /etc/safetyd/hil_walk_in_stop.toml /etc/safetyd/hil_camera_faults.toml
  printf '\n[[camera_fault]]\ncamera = 1\nkind = "freeze"\nstart_s = 40.0\nend_s = 50.0\n' >>/etc/safetyd/hil_camera_faults.toml
  scene_event hil_camera_faults.toml 40 4098 65  # RUN before the freeze (40 s after the start)
  echo "$EV_CMD"
  m3="$EV_STOP_FROM"  # the arm's standstill from the first stop of the chain on
  tl_wait "$m3" "$STOPPED" 10 || fail "the arm did not stop"
  tl_first "$m3" "$STOPPED"
}
camera_covered() {
  # A scene of its own (camera 0 covered 40-50 s after the start), so the row can start it again when the daemon
  # was stopped for another cause when the cover came (scene_event).
  cp /etc/safetyd/hil_walk_in_stop.toml /etc/safetyd/hil_camera_covered.toml
  printf '\n[[camera_fault]]\ncamera = 0\nkind = "cover"\nstart_s = 40.0\nend_s = 50.0\n' >>/etc/safetyd/hil_camera_covered.toml
  scene_event hil_camera_covered.toml 40 4099 65
  echo "$EV_CMD"
  m3="$EV_STOP_FROM"  # the arm's standstill from the first stop of the chain on
  tl_wait "$m3" "$STOPPED" 10 || fail "the arm did not stop"
  tl_first "$m3" "$STOPPED"
}

# The camera source stops delivering (a scene "stop" fault: camera 0 sends no frame 40-50 s after the daemon's
# start; the simulated source's own key, docs/hil.md). The daemon gets no pair, its camera timeout (1.9 s here)
# runs out, and it commands STOP/FAULT with the camera-timeout cause (0x1001); the arm accepts it and stops.
camera_frames_stop() {
  sc=/etc/safetyd/hil_camera_stop.toml
  cp /etc/safetyd/hil_walk_in_stop.toml "$sc"
  printf '\n[[camera_fault]]\ncamera = 0\nkind = "stop"\nstart_s = 40.0\nend_s = 50.0\n' >>"$sc"
  scene_event hil_camera_stop.toml 40 4097 65  # RUN before the camera goes silent (40 s after the start)
  exec_us="$EV_EXEC_US"; cmd="$EV_CMD"; echo "$cmd"
  m2="$EV_MARK"
  m3="$EV_STOP_FROM"  # the arm's standstill from the first stop of the chain on
  tl_wait "$m3" "$STOPPED" 10 || fail "the arm did not stop"
  st="$(tl_first "$m3" "$STOPPED")"; echo "$st"
  clock0="$(head -n 1 "$TL" | jnum clock_s)"
  # The silence begins at the scene's clock origin (the daemon's start-up line) + 40 s.
  origin="$(journalctl -u "$U" _PID="$(main_pid)" --no-pager | sed -n 's/.*scene clock origin at monotonic \([0-9.]*\) s.*/\1/p' | tail -n 1)"
  [ -n "$origin" ] || fail "no scene clock origin in the daemon's start-up line"
  awk -v o="$origin" -v c="$clock0" -v tc="$(echo "$cmd" | jnum t)" -v ts="$(echo "$st" | jnum t)" 'BEGIN {
    printf "camera silent from scene origin + 40 s: STOP accepted %.2f s and the arm at standstill %.2f s after it (camera timeout 1.9 s, 1 fps)\n", c + tc - (o + 40), c + ts - (o + 40) }'
  journalctl -u "$U" --no-pager | grep -m1 -E 'transition state=(STOP|FAULT) cause=camera-timeout' || true
}

# A pipeline stage stalls (a scene "hang" fault: camera 0's driver call does not return 40-70 s after the daemon's
# start, so the capture stage stops beating). The daemon's watchdog gate then withholds WATCHDOG=1 and systemd
# (WatchdogSec=2) kills and restarts it; meanwhile the output cycle has no fresh decision (STOP, stale decision) and
# at worst the arm's SCT catches the silence. The arm ends STOPPED, and the restarted process becomes active.
# The running process read its scene at start: the copy on disk loses the hang at once, so the restarted process
# runs clean (same file name, so the same config checksum and the arm's commissioning still holds).
stage_stall() {
  sc=/etc/safetyd/hil_stage_stall.toml
  cp /etc/safetyd/hil_walk_in_stop.toml "$sc"
  printf '\n[[camera_fault]]\ncamera = 0\nkind = "hang"\nstart_s = 40.0\nend_s = 70.0\n' >>"$sc"
  sed -i 's/^scenario = .*/scenario = "hil_stage_stall.toml"/' "$CONF"
  recommission_and_restart
  m="$RESTART_MARK"
  cp /etc/safetyd/hil_walk_in_stop.toml "$sc"
  pid="$(running_pid)" || exit 1
  n0="$(prop NRestarts)"; since="$(date +%s)"
  wait_arm_running 40  # before the stall
  m2="$(tl_line "$m" '"event":"command","cmd":"RUN"')"
  [ -n "$m2" ] || fail "no RUN before the stall"
  hil-until 120 sh -c "test \"\$(systemctl show -p NRestarts --value $U)\" -gt $n0" || fail "no restart after the stall"
  say "pid $pid restarted: new pid $(main_pid), restarts $(prop NRestarts) (was $n0)"
  journalctl -b --since "@$since" --no-pager | grep -E 'Watchdog timeout|stage-stalled|stage stalled' | head -n 3
  journalctl -b --since "@$since" --no-pager | grep -q 'safetyd.service: Watchdog timeout' ||
    fail "the restart was not systemd's watchdog"
  tl_wait "$m2" "$STOPPED" 30 || fail "the arm did not stop after the stall"
  tl_first "$m2" '"event":"command","cmd":"(STOP|FAULT)"' || true
  tl_first "$m2" '"event":"link_lost"' || true
  tl_first "$m2" "$STOPPED"
  hil-until 90 sh -c "test \"\$(systemctl show -p ActiveState --value $U)\" = active" || fail "not active again"
}


# ----------------------------------------------------------------------------------------------------------------
# Scenario replays (issue 8): every file of config/scenarios/, copied into the image unchanged
# (/usr/share/hil/scenarios), replayed end to end by the daemon under its unit. hil-scene rewrites only the timing
# (every event + D s, so that it comes once the restarted daemon can be at RUN; D = 0 when someone is there at the
# start) and the guest's lens, frame rate and arm pose; the checks come from the file's own truth (hil-scene truth:
# the people's waypoints and speeds, the camera_fault windows, the light switch).
SCN=/usr/share/hil/scenarios
# scenario_prepare NAME: writes /etc/safetyd/hil_s_NAME.toml and /tmp/truth.NAME; sets SD (the shift).
scenario_prepare() {
  src="$SCN/$1.toml"
  [ -f "$src" ] || fail "no $src in the image"
  SD="$(hil-scene shift "$src")" || fail "hil-scene shift $src"
  hil-scene rewrite "$src" "/etc/safetyd/hil_s_$1.toml" "$SD" || fail "hil-scene rewrite $src"
  hil-scene truth "/etc/safetyd/hil_s_$1.toml" >"/tmp/truth.$1" || fail "hil-scene truth"
  say "replaying $src ($(sed -n 's/^description = //p' "$src")), event times + $SD s; truth in scene seconds:"
  sed 's/^/  /' "/tmp/truth.$1"
}
# A number of robot.toml (the first "KEY = number" line), or $2 if the file leaves it out.
conf_num() { v="$(awk -v k="$1" '$1 == k && $2 == "=" { print $3; exit }' "$CONF")"; echo "${v:-$2}"; }
# The system response time T_r the fields are sized for (docs/safety.md): frame period + processing deadline +
# output cycle + arm reaction + stereo skew limit, in s.
response_time_s() {
  awk -v a="$(conf_num frame_period_ms 0)" -v b="$(conf_num processing_deadline_ms 0)" -v c="$(conf_num output_cycle_ms 0)" \
      -v d="$(conf_num arm_reaction_ms 0)" -v e="$(conf_num max_stereo_skew_ms 0)" 'BEGIN { printf "%.3f", (a + b + c + d + e) / 1000 }'
}
# Monotonic time (s) of the timeline line on stdin: the arm controller's clock at t = 0 plus its t.
tl_mono() { awk -v c="$(head -n 1 "$TL" | jnum clock_s)" -v t="$(jnum t)" 'BEGIN { printf "%.3f", c + t }'; }
# The file's own duration (the rewrite keeps it in a comment).
scene_duration() { sed -n 's/^duration_s = .*# HIL: \([0-9.]*\) + .*/\1/p' "/etc/safetyd/hil_s_$1.toml"; }

# The commissioning reference of the empty workspace for the scene robot.toml names (safety-eval reference: the
# scene without its people and faults, 60 frames, as tools/run-demo.sh records one), named in [perception]. A
# background model that starts from the first frame learns a person standing there as background: a cell that may
# start with someone in it needs the reference (docs/performance.md). $1: the reference file (in /etc/safetyd).
record_reference() {
  safety-eval reference --config "$CONF" --frames 60 --out "/etc/safetyd/$1" || fail "safety-eval reference failed"
  sed -i "/^\[perception\]\$/a reference_file = \"$1\"" "$CONF"
  grep -q "^reference_file = \"$1\"\$" "$CONF" || fail "config edit did not apply"
}
# scenario_replay NAME [--no-reference]
scenario_replay() {
  name="$1"
  scenario_prepare "$name"
  T=/tmp/truth.$name
  if [ "$SD" = 0 ] && grep -q '^person ' "$T"; then scenario_present "$name" "${2:-}"
  elif grep -qE '^(person|fault) ' "$T"; then scenario_events "$name"
  else scenario_empty "$name"; fi
}

# Protective entries and camera faults: the daemon at RUN before the first event; the entry gives STOP cause 2
# (protective field) accepted by safety-armsim from RUN, and the arm at standstill before the first closest approach
# of anyone (margin printed); every camera fault gives STOP/FAULT with that camera's cause at the arm within
# frames-to-detect x frame period + T_r of the fault's start (cover: 1 frame, freeze: diagnostics.frozen_frames);
# the arm ends STOPPED. Up to 3 attempts when the daemon was stopped for another cause (a TCG-latched fault) when an
# event came, as scene_event does; a late stop fails the row at once.
scenario_events() {
  name="$1"; T=/tmp/truth.$name
  entry="$(awk '$1 == "person" { if (e == "" || $4 < e) e = $4 } END { print e }' "$T")"
  closest="$(awk '$1 == "person" { if (c == "" || $6 < c) c = $6 } END { print c }' "$T")"
  f0="$(awk '$1 == "fault" { if (f == "" || $4 < f) f = $4 } END { print f }' "$T")"
  if [ -n "$entry" ] && { [ -z "$f0" ] || awk -v a="$entry" -v b="$f0" 'BEGIN { exit !(a <= b) }'; }; then
    first="$entry"; cause=2; limit="$(awk -v c="$closest" 'BEGIN { print int(c + 20) }')"
  else
    first="$f0"; kind="$(awk -v f="$f0" '$1 == "fault" && $4 == f { print $3; exit }' "$T")"
    case "$kind" in cover) cause=4099 ;; freeze) cause=4098 ;; stop) cause=4097 ;; *) fail "fault kind $kind" ;; esac
    limit="$(awk -v f="$f0" 'BEGIN { print int(f + 25) }')"
  fi
  tr="$(response_time_s)"; fp="$(awk -v a="$(conf_num frame_period_ms 0)" 'BEGIN { printf "%.3f", a / 1000 }')"
  ff="$(conf_num frozen_frames 2)"
  grep '^fault ' "$T" >/tmp/faults.$name || true
  USE_SCENE_DONE=""; ok=""
  for a in 1 2 3; do
    scene_event_attempt "hil_s_$name.toml" "${first%.*}" "$cause" "$limit" || continue
    origin="$(scene_origin)"; [ -n "$origin" ] || fail "no scene clock origin in the daemon's start-up line"
    echo "$EV_CMD"
    tl_wait "$EV_STOP_FROM" "$STOPPED" 10 || fail "the arm did not stop"
    st="$(tl_first "$EV_STOP_FROM" "$STOPPED")"; echo "$st"
    still="$(echo "$st" | tl_mono)"
    if [ "$cause" = 2 ]; then
      awk -v o="$origin" -v e="$entry" -v c="$closest" -v s="$still" -v tc="$(echo "$EV_CMD" | tl_mono)" 'BEGIN {
        printf "protective entry at scene %.2f s: STOP (cause 2) accepted %.2f s and the arm at standstill %.2f s after it; first closest approach %.2f s after the entry: margin %.2f s\n", e, tc - (o + e), s - (o + e), c - e, o + c - s
        exit !(s < o + c) }' || fail "the arm was not at standstill before the person's closest approach"
    fi
    # Every camera fault of the file: its cause at the arm, within the detection bound of its start.
    missed=""
    while read -r _ cam kind fs fe; do
      case "$kind" in cover) code=4099; n=1 ;; freeze) code=4098; n="$ff" ;; stop) code=4097; n=1 ;; *) fail "fault kind $kind" ;; esac
      left="$(awk -v o="$origin" -v f="$fe" -v u="$(cut -d' ' -f1 /proc/uptime)" 'BEGIN { l = int(o + f + 10 - u) + 1; print (l < 5 ? 5 : l) }')"
      tl_wait "$EV_MARK" "\"event\":\"command\",\"cmd\":\"(STOP|FAULT)\".*\"cause\":$code," "$left" &
      if ! reset_while $!; then
        say "attempt $a: no STOP/FAULT with cause $code (camera $cam $kind from scene $fs s); commands since RUN:"
        tl_since "$EV_MARK" | grep '"event":"command"' | tail -n 5
        journalctl -u "$U" _PID="$(main_pid)" --no-pager | grep -E 'transition state=(STOP|FAULT)' | tail -n 3
        missed=1; break
      fi
      fc="$(tl_first "$EV_MARK" "\"event\":\"command\",\"cmd\":\"(STOP|FAULT)\".*\"cause\":$code,")"; echo "$fc"
      awk -v o="$origin" -v f="$fs" -v t="$(echo "$fc" | tl_mono)" -v n="$n" -v p="$fp" -v r="$tr" 'BEGIN {
        b = n * p + r; printf "camera fault at scene %.2f s: its cause accepted at the arm %.2f s after its start (bound %d frame(s) x %.2f s + T_r %.3f s = %.2f s)\n", f, t - (o + f), n, p, r, b
        exit !(t - (o + f) <= b) }' || fail "the camera fault reached the arm later than its bound"
    done </tmp/faults.$name
    [ -z "$missed" ] || continue
    ok=1; say "scenario $name: every event seen on attempt $a"; break
  done
  [ -n "$ok" ] || fail "3 attempts, none showed every event of $name from RUN"
}

# Nobody in the room: the daemon reaches RUN and the arm runs; for the file's whole duration of scene time after the
# first RUN every command the arm accepted is listed. A stop for a person (warning or protective field) or for a
# camera fault the file does not have is a false stop and fails the row; a TCG-latched fault (deadline-missed,
# camera-timeout) is reset as an operator would, and said, as elsewhere.
scenario_empty() {
  name="$1"
  use_scene "hil_s_$name.toml"
  m="$RESTART_MARK"
  wait_arm_running 90
  r="$(tl_line "$m" '"event":"command","cmd":"RUN"')"; [ -n "$r" ] || fail "no RUN accepted"
  tl_first "$m" '"event":"command","cmd":"RUN"'
  dur="$(scene_duration "$name")"
  say "arm RUNNING; watching ${dur} s (the file's duration)"
  sleep "$dur" &
  reset_while $! || true
  tl_since "$r" | grep '"event":"command"' | sed -n 1,10p
  stops="$(tl_since "$r" | grep '"event":"command"' | grep -vc '"cmd":"RUN"')"
  say "over ${dur} s after the first RUN: $stops other command(s) accepted; arm now $(arm_state_now)"
  # A person (warning 1, protective 2) or a camera fault the file does not have (frozen 0x1002, covered 0x1003)
  # is a false stop; others (deadline-missed, camera-timeout under TCG load) are listed above.
  ! tl_since "$r" | grep -qE '"event":"command","cmd":"(STOP|SLOW|FAULT)".*"cause":(1|2|4098|4099),' ||
    fail "false stop in the empty room: $(tl_since "$r" | grep -m1 -E '"cause":(1|2|4098|4099),')"
  [ "$(arm_state_now)" = RUNNING ] || say "the arm is $(arm_state_now) at the end (the commands above say why)"
}

# Someone there from the first frame (the file's truth: start_s 0, and they stay): the daemon, started with them in
# the field, must never command RUN or SLOW while they are there. Watched for the file's duration + 10 s of scene
# time, with an operator's reset every 2 s (so a field wrongly judged clear would be released and shown); at least
# one reset must be refused with "someone is in the protective field", and the daemon must have reported the person.
# With --no-reference the daemon runs as safetyd-hil.toml has it, without a commissioning reference.
scenario_present() {
  name="$1"
  if [ "${2:-}" != --no-reference ]; then
    # The reference belongs to this scene only: later rows must not inherit it.
    trap 'sed -i "/^reference_file = \"hil_ref.bin\"\$/d" "$CONF"' EXIT
    trap 'exit 143' TERM  # the row's time limit: the EXIT trap still cleans up
    sed -i "s/^scenario = .*/scenario = \"hil_s_$name.toml\"/" "$CONF"
    record_reference hil_ref.bin
    say "commissioning reference of the empty workspace recorded: /etc/safetyd/hil_ref.bin"
  else
    say "no commissioning reference (safetyd-hil.toml as it is)"
  fi
  use_scene "hil_s_$name.toml"
  m="$RESTART_MARK"
  hil-until 30 sh -c "journalctl -u $U _PID=\$(systemctl show -p MainPID --value $U) --no-pager | grep -q 'scene clock origin'" ||
    fail "no scene clock origin"
  origin="$(scene_origin)"
  # What the daemon itself says it started from (its start-up line), not what the row meant to give it.
  say "daemon: $(journalctl -u "$U" _PID="$(main_pid)" --no-pager | grep -o 'no commissioning reference[^;]*\|commissioning reference [^;]*' | head -n 1)"
  dur="$(scene_duration "$name")"
  end="$(awk -v o="$origin" -v d="$dur" 'BEGIN { print int(o + d + 10) + 1 }')"
  seen=0; refused=0; n=0
  while [ "$(cut -d. -f1 /proc/uptime)" -lt "$end" ]; do
    n=$((n + 1))
    st="$(prop StatusText)"
    if echo "$st" | grep -qE ', [1-9][0-9]* people'; then seen=$((seen + 1)); fi
    if safetyctl reset >/tmp/reset.out 2>&1; then say "operator reset accepted (daemon was: $st)"
    elif grep -q 'someone is in the protective field' /tmp/reset.out; then refused=$((refused + 1)); fi
    if tl_since "$m" | grep -qE '"event":"command","cmd":"(RUN|SLOW)"'; then break; fi
    sleep 2
  done
  tl_since "$m" | grep '"event":"command"' | sed -n 1,5p
  say "until scene time $dur + 10 s: $n polls, the person reported in $seen, resets refused (person in the field) $refused; daemon $(prop StatusText); arm $(arm_state_now)"
  ! tl_since "$m" | grep -qE '"event":"command","cmd":"(RUN|SLOW)"' ||
    fail "the arm was commanded to move with the person in the field: $(tl_since "$m" | grep -m1 -E '"cmd":"(RUN|SLOW)"')"
  [ "$(arm_state_now)" = STOPPED ] || fail "the arm is $(arm_state_now)"
  [ "$seen" -gt 0 ] || fail "the daemon never reported the person (no RUN, but not for the person)"
  [ "$refused" -gt 0 ] || fail "no reset was refused for the person in the field"
  if grep -q '^switch ' "/tmp/truth.$name"; then
    say "light switch (scene s): $(grep '^switch ' "/tmp/truth.$name" | tr '\n' ' '); the daemon's transitions:"
    journalctl -u "$U" _PID="$(main_pid)" --no-pager | grep -E 'transition state=' | tail -n 5
  fi
}

"$@"
