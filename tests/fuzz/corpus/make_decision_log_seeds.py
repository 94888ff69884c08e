#!/usr/bin/env python3
"""Seeds for fuzz_decision_log: short stretches cut at record boundaries from a real decision log.

    tests/fuzz/corpus/make_decision_log_seeds.py LOG.sdl tests/fuzz/corpus/fuzz_decision_log

LOG.sdl: a daemon decision log (daemon.decision_log_folder, e.g. from tools/soak.sh). Each seed is one mode byte
(1: the harness recomputes the frame checks, 0: raw bytes) + the header + a few consecutive records, chosen to
cover records with persons, with events, a reset step and a gap record (layout: safety/decision_log.hpp).
"""
import struct, sys

log, out = sys.argv[1], sys.argv[2]
b = open(log, "rb").read()
assert b[:8] == b"SDDLOG\r\n"
pos = 12
frames = []
while pos + 4 <= len(b):
    n = struct.unpack_from("<I", b, pos)[0]
    frames.append(b[pos:pos + 8 + n])
    pos += 8 + n
head, recs = b[:12] + frames[0], frames[1:]

def persons(r):  # a record without persons is ~455 bytes; each person adds 69
    return len(r) > 700

def kind(r):
    return r[4 + 8]

picks = {"first": 0}
for i, r in enumerate(recs):
    if "persons" not in picks and persons(r): picks["persons"] = i
    if "reset" not in picks and kind(r) == 1: picks["reset"] = i
    if "gap" not in picks and kind(r) == 2: picks["gap"] = i
for name, i in picks.items():
    stretch = b"".join(recs[i:i + 3])
    for mode in (0, 1):
        open(f"{out}/seed_{name}_{mode}.bin", "wb").write(bytes([mode]) + head + stretch)
open(f"{out}/seed_header_only_1.bin", "wb").write(bytes([1]) + head)
print(f"{len(recs)} records; seeds for {sorted(picks)}")
