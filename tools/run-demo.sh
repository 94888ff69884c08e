#!/usr/bin/env bash
# The README's first command: builds the release preset and runs safetyd on the simulated scene in-process
# (config/demo.toml), printing one status line per second and the decisions on stdout.
# The arm controller is the simulated stand-in (the start-up log says so); the status line shows the commanded
# state, its cause, the minimum person-robot distance and the pipeline latency.
#   tools/run-demo.sh [extra safetyd options]      Ctrl-C stops it (every output is driven to STOP first).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/install-deps.sh
build=${SAFETYD_DEMO_BUILD:-build/release}
cmake --preset release -B "$build" >/dev/null
cmake --build "$build" --target safetyd safetyctl safety-eval -j "$(nproc)"
mkdir -p out/demo
"$build/daemon/safetyd/safetyd" --check-config config/demo.toml
# Commissioning: the empty room (the scenario without its people) recorded once into the reference the daemon loads.
"$build/tools/safety-eval/safety-eval" reference --config config/demo.toml --frames 60 --out out/demo/reference.bin
exec "$build/daemon/safetyd/safetyd" --config config/demo.toml "$@"
