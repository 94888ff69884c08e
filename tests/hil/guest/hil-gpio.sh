#!/bin/sh
# Guest-side checks of the crash-latched restart and (later) the GPIO rows: hil-gpio.sh CHECK. Each check prints
# what it saw and exits 0 only when the property holds. Run by hil-checks.sh (checks/daemon.checks, appended rows).
# Self-contained on purpose: the rows before it (hil-safetyd.sh) edit the config and restart the arm controller,
# so every row here starts from the pristine HIL config (/usr/share/hil/safetyd-hil.toml) and its own arm start.
set -u
U=safetyd
CONF=/etc/safetyd/robot.toml
PRISTINE=/usr/share/hil/safetyd-hil.toml
MARKER=/run/safetyd/running  # daemon.run_marker in safetyd-hil.toml
TL=/run/hil/armsim.jsonl

prop() { systemctl show -p "$1" --value "$U"; }
say() { echo "$*"; }
fail() { { echo "FAIL: $*"; systemctl status --no-pager -n 20 "$U" 2>&1 | sed 's/^/    /'; } >&2; exit 1; }
up_s() { cut -d. -f1 /proc/uptime; }
tl_mark() { if [ -f "$TL" ]; then wc -l <"$TL"; else echo 0; fi; }
tl_since() { tail -n +"$(( $1 + 1 ))" "$TL"; }
arm_state_now() { grep '"event":"arm_state"' "$TL" | tail -n 1 | sed -n 's/.*"state":"\([A-Z]*\)".*/\1/p'; }
# The executed daemon's PID (never systemd's set-up child "(safetyd)", never 0).
daemon_pid() {
  hil-until 120 sh -c "p=\$(systemctl show -p MainPID --value $U); test \"\$p\" -gt 0 && test \"\$(cat /proc/\$p/comm)\" = safetyd" ||
    fail "safetyd is not running"
  prop MainPID
}
status_field() { safetyctl status 2>/dev/null | awk -v k="$1" '$1 == k { print $2; exit }'; }

# The pristine config, the arm controller commissioned with its checksum (as hil-safetyd.sh armsim_start does),
# root in the reset group, and the daemon started (READY=1) and brought to RUN: a FAULT latched meanwhile (the
# marker a previous row's failed start left, or a TCG stall) is reset as an operator would, and said so.
fresh_start_running() {
  systemctl stop "$U" 2>/dev/null || true
  cp "$PRISTINE" "$CONF" || fail "cannot restore the HIL config"
  id -nG root | grep -qw safetyd-operators || usermod -aG safetyd-operators root || fail "cannot make root an operator"
  out="$(safetyd --check-config "$CONF")" || { echo "$out"; fail "safetyd --check-config failed"; }
  c64="$(echo "$out" | awk '$1 == "checksum" && $2 == "fnv1a64" { print $3 }')"
  c32="$(bash -c "printf '0x%08x' \$(( ($c64 ^ ($c64 >> 32)) & 0xFFFFFFFF ))")"
  mkdir -p /run/hil
  printf 'HIL_CHECKSUM=%s\nHIL_ARMSIM_EXTRA=\n' "$c32" >/run/hil/armsim.env
  systemctl restart hil-armsim.service || fail "hil-armsim.service did not start"
  hil-until 30 grep -q '"event":"socketcan"' "$TL" || fail "safety-armsim did not open vcan0"
  [ -f "$MARKER" ] && say "run marker present before the start (a previous run did not end cleanly)"
  systemctl start "$U" || fail "start failed"
  end=$(( $(up_s) + ${1:-180} ))
  until [ "$(arm_state_now)" = RUNNING ]; do
    [ "$(up_s)" -lt "$end" ] || fail "the arm is not RUNNING within ${1:-180} s (state $(arm_state_now), daemon $(prop StatusText))"
    if safetyctl reset >/tmp/gpio-reset.out 2>&1; then say "operator reset accepted (daemon was $(prop StatusText))"; fi
    sleep 2
  done
  say "daemon pid $(daemon_pid) running, arm RUNNING"
}

# Issue 8: "safetyd killed with SIGKILL (systemd restarts it; the arm stays stopped until reset)". With automatic
# restart configured (safetyd-hil.toml) and nobody in the scene (the person enters 400 s after a start), the restarted
# daemon finds its run marker and latches FAULT "previous run ended abnormally": for >= 10 s after its READY=1 the
# arm stays STOPPED and no RUN/SLOW reaches it, though the field is clear; after `safetyctl reset` it runs.
sigkill_latched() {
  fresh_start_running 180
  pid="$(daemon_pid)"; n0="$(prop NRestarts)"; m="$(tl_mark)"
  kill -KILL "$pid" || fail "kill failed"
  hil-until 60 sh -c "test \"\$(systemctl show -p NRestarts --value $U)\" -gt $n0" || fail "systemd did not restart it"
  # ActiveState active = READY=1 of the new process (its first healthy stereo pair: evidence is coming in).
  hil-until 180 sh -c "test \"\$(systemctl show -p ActiveState --value $U)\" = active" || fail "not active again"
  new="$(daemon_pid)"
  [ "$new" != "$pid" ] || fail "same pid"
  say "pid $pid killed; systemd restarted it as pid $new ($(prop NRestarts) restarts); marker: $(cat "$MARKER" 2>&1)"
  hil-until 30 sh -c "journalctl -u $U --no-pager | grep -q 'safetyd\\[$new\\]: .*previous run ended abnormally'" ||
    fail "the new process did not report the abnormal end"
  journalctl -u "$U" --no-pager | grep -m1 "safetyd\[$new\]: .*previous run ended abnormally"
  # Longer than the automatic restart would need (2 s clear time, 0.5 s minimum stop) once the evidence is complete.
  t_end=$(( $(up_s) + 10 )); n=0
  while [ "$(up_s)" -lt "$t_end" ]; do
    safetyctl status >/tmp/gpio-status 2>&1 || fail "safetyctl status failed: $(cat /tmp/gpio-status)"
    grep -qx 'decided_cause previous-run-abnormal' /tmp/gpio-status || { cat /tmp/gpio-status; fail "not latched"; }
    grep -qx 'state FAULT' /tmp/gpio-status || { cat /tmp/gpio-status; fail "not FAULT at the outputs"; }
    # Field clear: the scene has nobody before 400 s, and the daemon sees nobody. Under TCG at 1 fps the evidence
    # is complete only in some polls (min_distance_mm > 0: nobody seen with complete evidence); counted, not required.
    grep -qx 'people 0' /tmp/gpio-status || { cat /tmp/gpio-status; fail "someone is seen in the field"; }
    d="$(awk '$1 == "min_distance_mm" { print $2 }' /tmp/gpio-status)"
    [ "${d:-0}" -gt 7200 ] && n=$((n + 1))
    [ "$(arm_state_now)" = STOPPED ] || fail "the arm is $(arm_state_now) after the kill"
    sleep 1
  done
  ! tl_since "$m" | grep -qE '"event":"command","cmd":"(RUN|SLOW)"' || fail "the arm was commanded to move without a reset"
  say "10 s after READY=1: FAULT previous-run-abnormal, nobody seen in any poll (complete evidence in $n polls), arm $(arm_state_now), no RUN/SLOW accepted"
  m2="$(tl_mark)"
  hil-until 60 sh -c 'safetyctl reset >/tmp/gpio-reset.out 2>&1' || { cat /tmp/gpio-reset.out; fail "reset refused for 60 s"; }
  say "reset: $(cat /tmp/gpio-reset.out)"
  hil-until 60 sh -c "tail -n +$(( m2 + 1 )) $TL | grep -q '\"event\":\"arm_state\",\"state\":\"RUNNING\"'" ||
    fail "the arm did not run after the reset (daemon $(prop StatusText))"
  tl_since "$m2" | grep -m1 '"event":"command","cmd":"RUN"'
  tl_since "$m2" | grep -m1 '"event":"arm_state","state":"RUNNING"'
}

"$@"
