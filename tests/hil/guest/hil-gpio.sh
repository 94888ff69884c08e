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

# fresh_start TIMEOUT [ARMSIM_EXTRA]: the pristine config (with the GPIO outputs on when ARMSIM_EXTRA is given: the
# arm controller then plays the GPIO wiring), the arm controller commissioned with its checksum (as hil-safetyd.sh
# armsim_start does), root in the reset group, and the daemon started (READY=1). fresh_start_running also brings it
# to RUN: a FAULT latched meanwhile (the marker a previous row's failed start left, or a TCG stall) is reset as an
# operator would, and said so.
fresh_start() {
  systemctl stop "$U" 2>/dev/null || true
  cp "$PRISTINE" "$CONF" || fail "cannot restore the HIL config"
  if [ -n "${2:-}" ]; then gpio_config; fi
  if [ -n "${3:-}" ]; then sed -i "s/^scenario = .*/scenario = \"$3\"/" "$CONF"; fi
  # The commissioning reference of the empty workspace (hil-safetyd.sh record_reference), when a row asks for it.
  if [ -n "${HIL_REFERENCE:-}" ]; then
    safety-eval reference --config "$CONF" --frames 60 --out /etc/safetyd/hil_ref.bin || fail "safety-eval reference failed"
    sed -i '/^\[perception\]$/a reference_file = "hil_ref.bin"' "$CONF"
    grep -q '^reference_file = "hil_ref.bin"$' "$CONF" || fail "config edit did not apply"
    say "commissioning reference of the empty workspace recorded: /etc/safetyd/hil_ref.bin"
  fi
  id -nG root | grep -qw safetyd-operators || usermod -aG safetyd-operators root || fail "cannot make root an operator"
  out="$(safetyd --check-config "$CONF")" || { echo "$out"; fail "safetyd --check-config failed"; }
  c64="$(echo "$out" | awk '$1 == "checksum" && $2 == "fnv1a64" { print $3 }')"
  c32="$(bash -c "printf '0x%08x' \$(( ($c64 ^ ($c64 >> 32)) & 0xFFFFFFFF ))")"
  mkdir -p /run/hil
  printf 'HIL_CHECKSUM=%s\nHIL_ARMSIM_EXTRA=%s\n' "$c32" "${2:-}" >/run/hil/armsim.env
  systemctl restart hil-armsim.service || fail "hil-armsim.service did not start"
  hil-until 30 grep -q '"event":"socketcan"' "$TL" || fail "safety-armsim did not open vcan0"
  [ -f "$MARKER" ] && say "run marker present before the start (a previous run did not end cleanly)"
  systemctl start "$U" || fail "start failed"
  say "daemon started (READY=1), pid $(daemon_pid); arm controller extra options: ${2:-none}"
}
fresh_start_running() {
  fresh_start "$@"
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

# ----------------------------------------------------------------------------------------------------------------
# GPIO rows: the real libgpiod code of safetyd's dual-channel output on a gpio-sim chip of its own ("safetyd-gpio",
# 7 lines in the daemon's default order: permission A, permission B, full speed, read-back A, read-back B, EDM,
# reset), and safety-armsim as the wiring and the contactor on its sim side (--gpio-sim-dir): it feeds each output
# back to its read-back input and drives the EDM input from its contactor; the arm moves only with the contactor
# closed, so RUNNING needs both the CAN command and the GPIO permission.
GCFG=/sys/kernel/config/gpio-sim/safetyd
gpio_chip() {
  if [ ! -d "$GCFG" ]; then
    mkdir "$GCFG" "$GCFG/bank0" || fail "cannot create the gpio-sim chip"
    echo safetyd-gpio >"$GCFG/bank0/label"
    echo 7 >"$GCFG/bank0/num_lines"
    i=0
    for n in perm-a perm-b full-speed fb-a fb-b edm reset; do
      mkdir "$GCFG/bank0/line$i"; echo "$n" >"$GCFG/bank0/line$i/name"; i=$((i + 1))
    done
    echo 1 >"$GCFG/live" || fail "gpio-sim chip did not go live"
  fi
  GCHIP="$(cat "$GCFG/bank0/chip_name")"
  SIM="/sys/devices/platform/$(cat "$GCFG/dev_name")/$GCHIP"
  # What the robot's udev rule (systemd/70-safetyd.rules) does: the chip belongs to group safetyd.
  chgrp safetyd "/dev/$GCHIP" && chmod 0660 "/dev/$GCHIP" || fail "cannot give /dev/$GCHIP to group safetyd"
  [ -f "$SIM/sim_gpio6/pull" ] || fail "no sim side at $SIM"
}
# The daemon's GPIO outputs on, by label; read-back and EDM times scaled for TCG (1 s settle/discrepancy, 3 s EDM:
# the arm controller's wiring loop runs every 10 ms natively, but TCG stalls it for hundreds of ms).
gpio_config() {
  awk '/^\[outputs.gpio\]$/ { print; print "enabled = true"; print "chip = \"safetyd-gpio\"";
         print "readback_settle_ms = 1000.0"; print "discrepancy_ms = 1000.0"; print "edm_time_ms = 3000.0"; skip = 1; next }
       skip && /^enabled = / { skip = 0; next } { print }' "$PRISTINE" >"$CONF"
  grep -q '^chip = "safetyd-gpio"$' "$CONF" || fail "GPIO config edit did not apply"
}
# Waits up to $1 s for both permissions energised, resetting latched faults as an operator would (a TCG stall can
# latch deadline-missed right after RUN was reached; every FAULT de-energises the outputs, as it must).
outs_energised() {
  end=$(( $(up_s) + $1 ))
  until [ "$(lv 0)$(lv 1)" = 11 ]; do
    [ "$(up_s)" -lt "$end" ] || fail "outputs $(outs) for $1 s (daemon $(prop StatusText))"
    safetyctl reset >/tmp/gpio-reset.out 2>&1 && say "operator reset accepted (daemon was $(prop StatusText))"
    sleep 2
  done
}
# The journal of one daemon process and systemd's lines about the unit (why a process ended).
why_ended() { journalctl -u "$U" --no-pager | grep -E "safetyd\[$1\]|systemd\[1\]: safetyd" | tail -n "${2:-12}"; }
WIRING() { echo "--gpio-sim-dir $SIM --gpio-offsets 0,1,2,3,4,5${1:+ $1}"; }
lv() { cat "$SIM/sim_gpio$1/value"; }
outs() { echo "perm_a=$(lv 0) perm_b=$(lv 1) full_speed=$(lv 2)"; }

# The two permission outputs follow the daemon's decision: energised while it commands RUN (the arm runs, which it
# can only do with its contactor closed), de-energised for the protective STOP when the scene's person walks in
# (a copy of the HIL scene: in 120 s after the start, 10 s at the closest point, out again), and energised again by
# the automatic restart once the field is clear. The stop is the daemon's own decision with the wiring intact: not
# vcan0 down (a failed CAN send makes the output stage force_stop() every channel, and GpioStopOutput latches that
# for good: docs/hil.md, known problem) and not the arm controller stopped (its wiring then holds the read-backs
# energised, a read-back mismatch, correctly).
gpio_outputs_follow() {
  gpio_chip
  sed -e 's/^start_s = 400.0$/start_s = 120.0/' -e 's/^  wait_s = 20.0$/  wait_s = 10.0/' \
    /etc/safetyd/hil_walk_in_stop.toml >/etc/safetyd/hil_gpio_follow.toml
  grep -q '^start_s = 120.0$' /etc/safetyd/hil_gpio_follow.toml || fail "scene edit did not apply"
  fresh_start_running 110 "$(WIRING)" hil_gpio_follow.toml
  t0="$(up_s)"
  outs_energised 100
  say "RUN: $(outs); arm $(arm_state_now)"
  grep '"event":"gpio"' "$TL" | tail -n 1
  m="$(tl_mark)"
  # (FAULT with the person seen also counts: a TCG stall may latch one at the same time; it stops just the same.)
  hil-until 200 sh -c "systemctl show -p StatusText --value $U | grep -qE '^(STOP \(protective-field\)|FAULT .*, [1-9][0-9]* pe)'" ||
    fail "no protective stop for the person (daemon $(prop StatusText), outputs $(outs))"
  hil-until 10 sh -c "test \"\$(cat $SIM/sim_gpio0/value)\$(cat $SIM/sim_gpio1/value)\" = 00" ||
    fail "protective STOP but outputs $(outs)"
  say "person in the field: daemon $(prop StatusText); outputs $(outs)"
  # The person leaves after 10 s; automatic restart (2 s clear time) energises again. A TCG fault latched
  # meanwhile is reset as an operator would (said so).
  outs_energised 180
  say "field clear again: daemon $(prop StatusText); outputs $(outs)"
  tl_since "$m" | grep '"event":"gpio"' | head -n 4
}

# gpio_fault_row NAME ARM_FAULT: the arm controller's wiring has ARM_FAULT from its start; the daemon, started fresh,
# energises the outputs once it may run (automatic restart, or the operator's reset) and must catch the fault:
# FAULT with the GPIO output's cause (0x100B output-fault), every output de-energised, the arm STOPPED.
gpio_fault_row() {
  gpio_chip
  fresh_start 240 "$(WIRING "--arm-fault $2@0")"
  pid="$(daemon_pid)"; end=$(( $(up_s) + 240 ))
  # The output stage raises it (not the monitor): the sent state, as systemd's STATUS= shows it.
  until systemctl show -p StatusText --value "$U" | grep -q '^FAULT (output-fault)'; do
    [ "$(up_s)" -lt "$end" ] || fail "no output-fault within 240 s (daemon $(prop StatusText), outputs $(outs))"
    safetyctl reset >/dev/null 2>&1 || true  # releases other latches (start-up, TCG stalls) so it tries to energise
    sleep 2
  done
  journalctl -u "$U" --no-pager | grep "safetyd\[$pid\]: " | grep -iE -m4 "gpio|output|read-back|edm"
  hil-until 10 sh -c "test \"\$(cat $SIM/sim_gpio0/value)\$(cat $SIM/sim_gpio1/value)\$(cat $SIM/sim_gpio2/value)\" = 000" ||
    fail "outputs $(outs) after the fault"
  sleep 3
  [ "$(lv 0)$(lv 1)$(lv 2)" = 000 ] || fail "outputs $(outs) 3 s after the fault"
  [ "$(prop MainPID)" = "$pid" ] || { why_ended "$pid"; fail "the daemon (pid $pid) ended after the fault; now pid $(prop MainPID)"; }
  hil-until 20 sh -c "systemctl show -p StatusText --value $U | grep -q '^FAULT'" || fail "daemon $(prop StatusText)"
  # A read-back fault is only seen once energised (after the settle time), so the arm may have started: it must be
  # STOPPED now. (With the contactor that never pulls in it cannot have run at all.)
  hil-until 10 sh -c "grep '\"event\":\"arm_state\"' $TL | tail -n 1 | grep -q STOPPED" || fail "the arm is $(arm_state_now)"
  say "$2: daemon $(prop StatusText); outputs $(outs); arm $(arm_state_now) (RUNNING before: $(grep -c '"state":"RUNNING"' "$TL") times)"
}
# Read-back contact A stuck at its released level: the daemon's permission A read-back contradicts the command.
gpio_readback_mismatch() { gpio_fault_row gpio_readback_mismatch feedback_a_stuck; }
# The contactor never pulls in, so the EDM line stays at "released" while the daemon energises: EDM timeout.
gpio_edm_stuck() { gpio_fault_row gpio_edm_stuck contactor_welded; }

# A press on the reset line (sim side: pull-up for 1 s, inside the valid 120 ms - 4 s window) releases a latched
# FAULT only while the field is clear. The scene's person enters 120 s after the daemon's start and stays (a copy of
# the HIL scene). A SIGKILL first gives a latch that nothing but a reset clears (previous-run-abnormal, sigkill_latched):
# the press with the field clear is accepted and the outputs energise; with the person in the field the daemon is at
# STOP, and a press is refused (reset-refused with its reason) and the outputs stay off.
press_reset_line() {
  echo pull-up >"$SIM/sim_gpio6/pull"; sleep 1; echo pull-down >"$SIM/sim_gpio6/pull"
}
gpio_reset_line() {
  gpio_chip
  sed -e 's/^start_s = 400.0$/start_s = 120.0/' -e 's/^  wait_s = 20.0$/  wait_s = 600.0/' \
    /etc/safetyd/hil_walk_in_stop.toml >/etc/safetyd/hil_gpio_reset.toml
  grep -q '^start_s = 120.0$' /etc/safetyd/hil_gpio_reset.toml || fail "scene edit did not apply"
  echo pull-down >"$SIM/sim_gpio6/pull"
  fresh_start_running 240 "$(WIRING)" hil_gpio_reset.toml
  pid="$(daemon_pid)"; n0="$(prop NRestarts)"
  kill -KILL "$pid" || fail "kill failed"
  hil-until 60 sh -c "test \"\$(systemctl show -p NRestarts --value $U)\" -gt $n0" || fail "systemd did not restart it"
  hil-until 180 sh -c "test \"\$(systemctl show -p ActiveState --value $U)\" = active" || fail "not active again"
  pid="$(daemon_pid)"; t0="$(up_s)"
  hil-until 30 sh -c "systemctl show -p StatusText --value $U | grep -q previous-run-abnormal" || fail "not latched: $(prop StatusText)"
  say "after SIGKILL: pid $pid, $(prop StatusText), outputs $(outs)"
  end=$(( $(up_s) + 60 )); ok=
  while [ "$(up_s)" -lt "$end" ]; do
    since="$(date +%s)"
    press_reset_line
    sleep 2
    if [ "$(lv 0)$(lv 1)" = 11 ]; then ok=1; break; fi
    journalctl -u "$U" --since "@$since" --no-pager | grep -m1 'reset-refused' || true
  done
  [ -n "$ok" ] || fail "no press on the reset line released the latch within 60 s (daemon $(prop StatusText), outputs $(outs))"
  journalctl -u "$U" --no-pager | grep "safetyd\[$pid\]: " | grep -m1 'reset-accepted'
  say "field clear: a press on the reset line released the latch ($(( $(up_s) - t0 )) s after READY=1); outputs $(outs)"
  # The person comes 120 s after this process's start and stays: protective STOP, outputs off.
  # (A fault latched meanwhile by a TCG stall also stops; the refusal below then names that reason.)
  hil-until 240 sh -c "systemctl show -p StatusText --value $U | grep -qE '^(STOP|FAULT) .*, [1-9][0-9]* pe'" ||
    fail "the daemon did not see the person (daemon $(prop StatusText))"
  hil-until 10 sh -c "test \"\$(cat $SIM/sim_gpio0/value)\$(cat $SIM/sim_gpio1/value)\" = 00" || fail "STOP but outputs $(outs)"
  say "person in the field: daemon $(prop StatusText), outputs $(outs)"
  since="$(date +%s)"
  press_reset_line
  hil-until 20 sh -c "journalctl -u $U --since @$since --no-pager | grep -q 'reset-refused'" || fail "the press while occupied was not refused"
  journalctl -u "$U" --since "@$since" --no-pager | grep -m1 'reset-refused'
  sleep 3
  [ "$(lv 0)$(lv 1)" = 00 ] || fail "outputs $(outs) after a press with the person in the field"
  say "press while occupied refused; daemon $(prop StatusText), outputs $(outs)"
}


# Scenario replay of config/scenarios/present_at_start.toml (the file as copied into the image, rewritten by
# hil-scene: lens, frame rate, arm pose; no shift, since the person is there from the first frame and stays) with
# the GPIO outputs on: the daemon starts with the person in the field and must never let the arm move while they are
# there (the file's truth). For the file's duration + 10 s of scene time: both permissions stay de-energised in every
# poll, the arm accepts no RUN/SLOW and never runs, and presses on the reset line (1 s, inside the valid window)
# are refused; at least one refusal names the person ("someone is in the protective field"), and the daemon reports
# the person. No press may be accepted while they are there.
# With --no-reference: safetyd-hil.toml as it is, no commissioning reference.
scenario_present_at_start() {
  if [ "${1:-}" != --no-reference ]; then HIL_REFERENCE=1; else say "no commissioning reference"; fi
  gpio_chip
  src=/usr/share/hil/scenarios/present_at_start.toml; sc=/etc/safetyd/hil_s_present_at_start.toml
  [ "$(hil-scene shift "$src")" = 0 ] || fail "$src: nobody present at the start?"
  hil-scene rewrite "$src" "$sc" 0 || fail "hil-scene rewrite"
  say "replaying $src unshifted; truth (scene s): $(hil-scene truth "$sc")"
  echo pull-down >"$SIM/sim_gpio6/pull"
  fresh_start 240 "$(WIRING)" hil_s_present_at_start.toml
  pid="$(daemon_pid)"; m="$(tl_mark)"
  origin="$(journalctl -u "$U" _PID="$pid" --no-pager | sed -n 's/.*scene clock origin at monotonic \([0-9.]*\) s.*/\1/p' | tail -n 1)"
  [ -n "$origin" ] || fail "no scene clock origin in the daemon's start-up line"
  say "daemon: $(journalctl -u "$U" _PID="$pid" --no-pager | grep -o 'no commissioning reference[^;]*\|commissioning reference [^;]*' | head -n 1)"
  dur="$(sed -n 's/^duration_s = .*# HIL: \([0-9.]*\) + .*/\1/p' "$sc")"
  end="$(awk -v o="$origin" -v d="$dur" 'BEGIN { print int(o + d + 10) + 1 }')"
  n=0; seen=0; presses=0
  while [ "$(up_s)" -lt "$end" ]; do
    n=$((n + 1))
    [ "$(lv 0)$(lv 1)" = 00 ] || fail "outputs $(outs) with the person in the field (daemon $(prop StatusText))"
    prop StatusText | grep -qE ', [1-9][0-9]* people' && seen=$((seen + 1))
    if [ $((n % 3)) = 1 ]; then press_reset_line; presses=$((presses + 1)); else sleep 1; fi
    [ "$(arm_state_now)" = STOPPED ] || fail "the arm is $(arm_state_now) with the person in the field"
  done
  j="$(journalctl -u "$U" _PID="$pid" --no-pager)"
  echo "$j" | grep -m2 'reset-refused'
  ! echo "$j" | grep -q 'reset-accepted' || fail "a reset was accepted with the person in the field: $(echo "$j" | grep -m1 'reset-accepted')"
  refused="$(echo "$j" | grep -c 'reset-refused.*someone is in the protective field')"
  ! tl_since "$m" | grep -qE '"event":"command","cmd":"(RUN|SLOW)"' || fail "the arm was commanded to move"
  say "until scene time $dur + 10 s: $n polls with outputs $(outs), the person reported in $seen; $presses presses on the reset line, $refused refused for the person in the field; arm $(arm_state_now), no RUN/SLOW accepted"
  [ "$seen" -gt 0 ] || fail "the daemon never reported the person"
  [ "$refused" -gt 0 ] || fail "no press was refused for the person in the field"
}

"$@"
