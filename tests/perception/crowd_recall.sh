#!/usr/bin/env bash
# Perception in a crowd: safety-eval detect on the soak's generated "waiting" scene (8 people waiting at the room's
# edge and walking in one after the other, camera faults, 150 s at 160x120, seed 3) must cover every person with
# >= 200 visible pixels in >= 99 % of frames (issue 3's person_frame_recall target). This is the scene that showed
# the second background mode losing people (session 9: 1.000 with the paper's one-Gaussian model, 0.836 with
# second_mode_step 8). Known gap, not asserted here: with seed 5 the default reaches 0.980 (misses in the second
# after a covered lens clears, docs/performance.md).
#   crowd_recall.sh SAFETY_EVAL_BIN WORK_DIR
set -euo pipefail
evaltool=$1 work=$2
root=$(cd "$(dirname "$0")/../.." && pwd)
rm -rf "$work"
bash "$root/tools/soak.sh" --scene-only --seconds 150 --seed 3 --size 160x120 --work "$work"
"$evaltool" detect --scenario "$work/soak_scene.toml" --json > "$work/detect.json"
python3 - "$work/detect.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
pfr, frames = d["person_frame_recall"], d["person_frames"]
print(f"crowd_recall: person_frame_recall {pfr:.4f} over {frames} person-frames; per camera",
      [round(c["person_frame_recall"], 4) for c in d["cameras"]], "errors", d["errors"])
ok = frames > 1000 and pfr >= 0.99 and d["errors"] == 0
print("crowd_recall:", "PASS" if ok else "FAIL (target: >= 0.99 over > 1000 person-frames, no errors)")
sys.exit(0 if ok else 1)
PY
