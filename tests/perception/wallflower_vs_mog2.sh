#!/usr/bin/env bash
# Real frames against the reference tool: Wallflower "WavingTrees" (../shared/data, see its README; protocol of its
# script.txt: frames 0-247 in order, frame 247 scored against hand_segmented_00247.png). `safety-eval detect
# --wallflower DIR --compare-mog2` runs our perception and OpenCV's BackgroundSubtractorMOG2 (defaults, shadows
# as background) on the same frames in one process. Issue 3: beat MOG2 on real sequences. The product default (the
# second background mode at step 2, gated: BackgroundParams) must reach at least MOG2's F-measure on frame 247; the
# paper's one Gaussian per pixel (--second-mode-step 0, F 0.894 against 0.939, docs/performance.md) is printed beside
# it. Exit 77 (skipped, with the reason) where the data is absent.
#   wallflower_vs_mog2.sh SAFETY_EVAL_BIN SOURCE_DIR
set -euo pipefail
evaltool=$1 src=$2
data=${SAFETYD_DATA:-$src/../shared/data}
dir=$data/wallflower-wavingtrees
if [[ ! -f $dir/hand_segmented_00247.png ]]; then
  echo "wallflower_vs_mog2: SKIP: real data folder $dir is absent (set SAFETYD_DATA to the shared data folder)"
  exit 77
fi
out=$("$evaltool" detect --wallflower "$dir" --compare-mog2 --json)
default=$("$evaltool" detect --wallflower "$dir" --json --second-mode-step 0)
python3 - "$out" "$default" <<'PY'
import json, sys
d, base = json.loads(sys.argv[1]), json.loads(sys.argv[2])
ours, mog2 = d["f_measure"], d["mog2"]["f_measure"]
print(f"wallflower_vs_mog2: frame {d['eval_frame']}: product default F {ours:.4f} (P {d['precision']:.4f}"
      f" R {d['recall']:.4f}), MOG2 F {mog2:.4f} (P {d['mog2']['precision']:.4f} R {d['mog2']['recall']:.4f}),"
      f" one Gaussian (step 0) F {base['f_measure']:.4f}; global changes {d['global_change_frames']}; errors {d['errors']}, {base['errors']}")
ok = d["errors"] == 0 and base["errors"] == 0 and ours >= mog2
print("wallflower_vs_mog2:", "PASS" if ok else "FAIL (target: product default F >= MOG2's F on frame 247, no errors)")
sys.exit(0 if ok else 1)
PY
