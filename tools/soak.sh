#!/usr/bin/env bash
# Soak: the real daemon (safetyd, simulator source unpaced) over a long generated scenario, with seeded person
# visits and seeded camera faults, driven by an operator who resets with `safetyctl reset` whenever the arm is held
# in FAULT or by the restart interlock. Afterwards `safety-eval soak` scores the daemon's decision log against the
# simulator's truth (replay differences, missed stops, unexplained faults), and this script checks RSS and the
# output cycle's lateness (safetyd's status: output_lateness_us) against the CAN SCT tolerance.
#
#   tools/soak.sh [--seconds S] [--seed N] [--size WxH] [--build DIR] [--work DIR] [--fifo PRIO] [--cpus LIST]
#                 [--output-cpus LIST] [--nice N] [--scene waiting|visits] [--render-fifo PRIO] [--paced]
#                 [--speed X] [--scene-only] [--scenario FILE]
#
# --fifo, --cpus and --output-cpus set daemon.sched_fifo_priority, daemon.cpu_affinity and
# daemon.output_cpu_affinity (as a deployment does: the daemon's threads on their own cores, above the rest of the
# machine); --nice N starts safetyd at that nice level (its other threads, e.g. the simulator's render thread that
# stands in for the cameras). They need root (or LimitRTPRIO / LimitNICE). Unpaced, the pipeline thread is CPU-bound,
# which a camera-paced deployment never is: on its core it meets the kernel's RT throttling (sched_rt_runtime_us),
# which also holds an RT output thread on that core; --output-cpus puts the output cycle on another core.
# --render-fifo sets cameras.sim_render_fifo_priority: the simulator's render thread (the cameras' stand-in) at
# SCHED_FIFO, so that the host's load cannot starve the "cameras" (real ones are not delayed by it).
# --paced keeps cameras.realtime = true (frames at the scene's fps, wall time = simulated time), as deployed: no
# thread is CPU-bound, so SCHED_FIFO threads do not meet RT throttling; unpaced (default) is faster than real time.
# --scenario FILE runs that scenario (its size must match --size) instead of generating one from the seed.
# --scene-only writes the generated scenario to WORK/soak_scene.toml and exits (no daemon): the perception
# regression test runs `safety-eval detect` on it.
# --speed X is paced at X times real time (cameras.sim_time_scale): faster than real time, yet no thread is CPU-bound
# while the daemon keeps up, and when it does not, frames are dropped as a live camera drops them.
#
# Defaults: 3600 s of simulated time, seed 1, 320x240 (the rig's focal length scaled with it), build/rel.
# Exit 0 when every property holds; the figures are printed as "soak: key value" lines.
set -euo pipefail
seconds=3600
seed=1
size=320x240
build=build/rel
work=""
ci=0
scene_only=0
scenario_file=""
fifo=0
cpus=""
output_cpus=""
nice_level=0
scene=waiting
render_fifo=""
paced=0
speed=1
while [[ $# -gt 0 ]]; do
  case "$1" in
    --ci) ci=1; shift ;;
    --scene-only) scene_only=1; shift ;;
    --scenario) scenario_file=$2; shift 2 ;;
    --seconds) seconds=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --size) size=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    --fifo) fifo=$2; shift 2 ;;
    --cpus) cpus=$2; shift 2 ;;
    --output-cpus) output_cpus=$2; shift 2 ;;
    --nice) nice_level=$2; shift 2 ;;
    --scene) scene=$2; shift 2 ;;
    --render-fifo) render_fifo=$2; shift 2 ;;
    --paced) paced=1; shift ;;
    --speed) speed=$2; paced=1; shift 2 ;;
    *) echo "usage: $0 [--seconds S] [--seed N] [--size WxH] [--build DIR] [--work DIR] [--fifo PRIO] [--cpus LIST] [--output-cpus LIST] [--nice N] [--scene waiting|visits] [--render-fifo PRIO] [--paced] [--speed X] [--ci] [--scene-only] [--scenario FILE]" >&2
       exit 2 ;;
  esac
done
root=$(cd "$(dirname "$0")/.." && pwd)
[[ "$build" = /* ]] || build="$root/$build"
safetyd="$build/daemon/safetyd/safetyd"
safetyctl="$build/tools/safetyctl/safetyctl"
evaltool="$build/tools/safety-eval/safety-eval"
[[ $scene_only -eq 1 ]] || for b in "$safetyd" "$safetyctl" "$evaltool"; do [[ -x "$b" ]] || { echo "soak: $b not built" >&2; exit 2; }; done
if [[ -z "$work" ]]; then work=$(mktemp -d /tmp/safetyd-soak.XXXXXX); fi
mkdir -p "$work"
rm -rf "$work/log" "$work/rss.txt"
width=${size%x*}
height=${size#*x}

# The scenario, all from the seed. --scene waiting (default; the CI short soak): visits every 12-28 s (a person walks from a waiting place at the room's edge,
# outside every field, to a random point 0.3-3.5 m from the base's edge, stays 1-8 s, and walks back), shared out
# over the 8 people a scenario may have (64 waypoints each); and the scenario's 16 camera faults (cover or freeze,
# 1-4 s, a random camera) at random moments, at least 20 s apart so each is reset before the next.
# With eight people always in the room (four of the waiting places in the arm column's shadow for one camera, hence
# one-camera persons bounded at 0 m) the arm never runs, which makes "no missed stop" weak evidence.
# --scene visits: the people come one after the other: person k enters through the wall at a random point in the
# k-th eighth of the run (after 10-25 s of empty room), walks to random points 0.3-3.5 m from the base's edge
# (stays 1-8 s each) and back to random points at the room's edge (2-15 s), and leaves through the wall 10-25 s
# before the eighth ends: the arm runs in the empty stretches and restarts after each person.
if [[ -n "$scenario_file" ]]; then
  cp "$scenario_file" "$work/soak_scene.toml"
  echo "soak: scenario $work/soak_scene.toml (from $scenario_file)"
else
python3 - "$work/soak_scene.toml" "$seconds" "$seed" "$width" "$height" "$scene" <<'PY'
import math, random, sys
path, seconds, seed, w, h = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
scene = sys.argv[6]
rng = random.Random(seed)
scale = w / 640.0
out = ["version = 1", 'name = "soak"', f'description = "soak, seed {seed}, {seconds:.0f} s"', f"seed = {seed}",
       f"duration_s = {seconds:.3f}", "[rig.intrinsics]", f"width = {w}", f"height = {h}",
       f"fx = {160.0 * scale:.4f}", f"fy = {160.0 * scale:.4f}", f"cx = {(w - 1) / 2:.4f}", f"cy = {(h - 1) / 2:.4f}"]
homes = [(-3.7, -3.7), (-3.7, 3.7), (4.7, 3.7), (4.7, -3.7), (-3.7, -1.8), (-3.7, 1.8), (4.7, -1.8), (4.7, 1.8)]
people = [{"home": homes[i], "free_at": 0.0, "wps": [(homes[i], 1.0, 0.0)]} for i in range(8)]
visits = 0
def target_point():
    # a random point 0.3-3.5 m from the base's edge, inside the room
    ang = rng.uniform(0, 2 * math.pi)
    r = rng.uniform(0.9, 3.8)
    return max(-3.5, min(4.5, r * math.cos(ang))), max(-3.5, min(3.5, r * math.sin(ang)))
def edge_point():
    # 0.3 m inside a random wall of the room (x -4..5, y -4..4), away from the corners
    side = rng.randrange(4)
    if side == 0: return (-3.7, rng.uniform(-3.4, 3.4))
    if side == 1: return (4.7, rng.uniform(-3.4, 3.4))
    if side == 2: return (rng.uniform(-3.4, 4.4), -3.7)
    return (rng.uniform(-3.4, 4.4), 3.7)
if scene == "waiting":
    t = rng.uniform(1.0, 5.0)
    while t < seconds - 20.0:
        free = [p for p in people if p["free_at"] <= t and len(p["wps"]) <= 62]
        if free:
            p = rng.choice(free)
            (hx, hy), _, _ = p["wps"][-1]
            # the previous waypoint's wait lasts until this visit starts
            last = p["wps"][-1]
            p["wps"][-1] = (last[0], last[1], last[2] + (t - p["free_at"]))
            tx, ty = target_point()
            v1, v2, wait = rng.uniform(0.6, 1.6), rng.uniform(0.8, 1.5), rng.uniform(1.0, 8.0)
            d = math.hypot(tx - hx, ty - hy)
            p["wps"].append(((tx, ty), v1, wait))
            p["wps"].append(((hx, hy), v2, 0.0))
            p["free_at"] = t + d / v1 + wait + d / v2 + 0.5
            visits += 1
        t += rng.uniform(12.0, 28.0)
if scene == "visits":
    slot = seconds / 8.0
    for i, p in enumerate(people):
        t0 = i * slot + rng.uniform(10.0, 25.0)
        t_end = (i + 1) * slot - rng.uniform(10.0, 25.0)
        cur = edge_point()
        wps = [(cur, 1.0, 0.0)]
        t = t0
        while len(wps) <= 61:
            tx, ty = target_point()
            back = edge_point()
            v1, v2, wait, pause = rng.uniform(0.6, 1.6), rng.uniform(0.8, 1.5), rng.uniform(1.0, 8.0), rng.uniform(2.0, 15.0)
            dur = math.hypot(tx - cur[0], ty - cur[1]) / v1 + wait + math.hypot(back[0] - tx, back[1] - ty) / v2 + pause
            if t + dur > t_end:
                break
            wps += [((tx, ty), v1, wait), (back, v2, pause)]
            t += dur
            cur = back
            visits += 1
        p["wps"] = wps
        p["start_s"] = t0
for i, p in enumerate(people):
    if scene == "visits" and len(p["wps"]) < 3:
        continue  # no visit fits its stretch (a short run)
    out += ["[[person]]", f"id = {i + 1}", f"start_s = {p.get('start_s', 0.0):.3f}",
            "leave_at_end = " + ("true" if scene == "visits" else "false")]
    for (x, y), v, wait in p["wps"]:
        out += ["  [[person.waypoint]]", f"  x_m = {x:.3f}", f"  y_m = {y:.3f}", f"  speed_mps = {v:.2f}",
                f"  wait_s = {wait:.2f}"]
nf = 16 if seconds >= 400 else max(1, int(seconds // 25))
slots = seconds / nf
for k in range(nf):
    s = k * slots + rng.uniform(3.0, max(3.5, slots - 20.0))
    out += ["[[camera_fault]]", f"camera = {rng.randint(0, 1)}", f'kind = "{rng.choice(["cover", "freeze"])}"',
            f"start_s = {s:.3f}", f"end_s = {s + rng.uniform(1.0, 4.0):.3f}"]
open(path, "w").write("\n".join(out) + "\n")
print(f"soak: scenario {path}: {visits} visits by 8 people, {nf} camera faults")
PY
fi
[[ $scene_only -eq 0 ]] || exit 0

# The demo configuration, unpaced, manual restart (the operator resets), the decision log on, decisions to stdout
# (discarded: the stdout channel is the output the cycle drives).
group=$(id -gn)
# The detection capability this resolution gives at the demo's field edge: the 640x480 rig resolves a 200 mm
# object there (safety/detectability.hpp, checked at start-up); a coarser image only proportionally larger ones.
# (ISO 13855's intrusion distance is 850 mm for any d above 40 mm, so the fields do not change.)
dcap_mm=$(( (200 * 640 + width - 1) / width ))
(( dcap_mm < 200 )) && dcap_mm=200
(( dcap_mm > 2000 )) && dcap_mm=2000
sock="$work/ctl.sock"
sed -e "s|^scenario = .*|scenario = \"$work/soak_scene.toml\"|" \
    -e "s|^width = 640|width = $width|" -e "s|^height = 480|height = $height|" \
    -e "s|^realtime = true|realtime = $([[ $paced -eq 1 ]] && echo true || echo false)${render_fifo:+\nsim_render_fifo_priority = $render_fifo}\nsim_time_scale = $speed|" \
    -e "s|^restart = .*|restart = \"manual\"|" \
    -e "s|^\[perception\]|[perception]\nmax_blob_px = $((width * height / 2))\ndetection_capability_mm = $dcap_mm|" \
    -e "s|^socket_path = .*|socket_path = \"$sock\"|" -e "s|^reset_group = .*|reset_group = \"$group\"|" \
    -e "s|^recorder_folder = .*|recorder_folder = \"$work/events\"|" \
    -e "s|^output_folder = .*|decision_log_folder = \"$work/log\"\ndecision_log_file_mb = 256\ndecision_log_files = 1000|" \
    -e "s|^status_period_ms = .*|status_period_ms = 60000.0\nsched_fifo_priority = $fifo${cpus:+\ncpu_affinity = [$cpus]}${output_cpus:+\noutput_cpu_affinity = [$output_cpus]}|" \
    -e "s|^reference_file = .*|reference_file = \"$work/reference.bin\"|" \
    "$root/config/demo.toml" > "$work/soak.toml"
# Commissioning, as tools/run-demo.sh does: the soak scene's empty room recorded into the reference it loads.
"$evaltool" reference --config "$work/soak.toml" --frames 60 --out "$work/reference.bin" > "$work/reference.txt"
"$safetyd" --check-config "$work/soak.toml" > "$work/check.txt"
sct_ms=$(sed -n 's/^sct_ms = \([0-9.]*\).*/\1/p' "$work/soak.toml")
cycle_ms=$(sed -n 's/^output_cycle_ms = \([0-9.]*\).*/\1/p' "$work/soak.toml")

nice -n "$nice_level" "$safetyd" --config "$work/soak.toml" > /dev/null 2> "$work/safetyd.err" &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
rss_kb() { awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2>/dev/null || true; }
started=$(date +%s)
rss_start=""; rss_end=""; rss_max=0; resets=0; last_status=""
warm_s=$(( seconds >= 600 ? 120 : 20 ))   # wall seconds: background models built, every buffer touched once
while kill -0 "$pid" 2>/dev/null; do
  sleep 0.3
  st=$("$safetyctl" --socket "$sock" status 2>/dev/null || true)
  [[ -n "$st" ]] || continue
  last_status=$st
  state=$(sed -n 's/^state \(.*\)/\1/p' <<<"$st")
  cause=$(sed -n 's/^cause \(.*\)/\1/p' <<<"$st")
  # The operator: a held arm (fault, restart interlock) gets a reset press; refusals (fault still present, person
  # in the field) are part of the job.
  if [[ "$state" == FAULT || "$cause" == *interlock* ]]; then
    "$safetyctl" --socket "$sock" reset > /dev/null 2>&1 || true
    resets=$((resets + 1))
  fi
  r=$(rss_kb); [[ -n "$r" ]] || continue
  (( r > rss_max )) && rss_max=$r
  echo "$(( $(date +%s) - started )) $r" >> "$work/rss.txt"
  rss_end=$r
done
wait "$pid" || true
trap - EXIT
wall=$(( $(date +%s) - started ))
# RSS after warm-up: the first sample past warm_s of wall time, or past a third of the run when it was shorter.
(( warm_s * 3 > wall )) && warm_s=$(( wall / 3 ))
rss_start=$(awk -v w="$warm_s" '$1 >= w {print $2; exit}' "$work/rss.txt" 2>/dev/null || true)
echo "$last_status" > "$work/last_status.txt"
lat=$(grep '^output_lateness_us' "$work/last_status.txt" || true)
echo "soak: wall_s $wall simulated_s $seconds size $size seed $seed paced $paced speed $speed"
echo "soak: resets_pressed $resets"
echo "soak: rss_kb start ${rss_start:-?} end ${rss_end:-?} max $rss_max (start = after ${warm_s} s of wall time)"
echo "soak: $lat (tolerance: sct $sct_ms ms - output cycle $cycle_ms ms)"
tail -n 3 "$work/safetyd.err" | sed 's/^/soak: safetyd: /'
set +e
"$evaltool" soak --scenario "$work/soak_scene.toml" --log "$work/log" > "$work/score.txt"
score=$?
sed 's/^/soak: /' "$work/score.txt"
set -e
ok=1
if [[ $ci -eq 1 ]]; then
  # --ci (the short soak in ctest, on a shared machine): replay and missed stops must hold; faults that the
  # scorer cannot tie to an injected fault (a starved host misses deadlines) and lateness are reported only.
  grep -q "replay differences 0, gaps 0" "$work/score.txt" || { echo "soak: FAIL: replay differences"; ok=0; }
  grep -q "missed stops 0" "$work/score.txt" || { echo "soak: FAIL: missed stops"; ok=0; }
else
  [[ $score -eq 0 ]] || { echo "soak: FAIL: decision log score (see above)"; ok=0; }
fi
if [[ -z "$rss_start" || -z "$rss_end" ]]; then
  echo "soak: FAIL: no RSS samples after warm-up"; ok=0
elif (( rss_end - rss_start > 8192 )); then
  # 8 MiB: a leak of 80 bytes per frame over the hour's 108 000 frames exceeds it.
  echo "soak: FAIL: RSS grew by $(( rss_end - rss_start )) kB after warm-up"; ok=0
fi
max_us=$(sed -n 's/.* max=\([0-9]*\).*/\1/p' <<<"$lat")
tol_us=$(python3 -c "print(int(($sct_ms - $cycle_ms) * 1000))")
if [[ -z "$max_us" ]]; then echo "soak: FAIL: no output lateness in the status"; ok=0
elif (( max_us > tol_us )); then
  if [[ $ci -eq 1 ]]; then echo "soak: note: output cycle late by ${max_us} us > ${tol_us} us (reported only with --ci)"
  else echo "soak: FAIL: output cycle late by ${max_us} us > ${tol_us} us"; ok=0; fi
fi
grep -q "source ended" "$work/safetyd.err" || { echo "soak: FAIL: safetyd did not run to the end of the scenario"; ok=0; }
[[ $ok -eq 1 ]] && echo "soak: PASS" || echo "soak: FAIL"
[[ $ok -eq 1 ]]
