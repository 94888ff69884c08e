# Shared helpers for the HIL scripts (sourced, not executed).
# Everything that is downloaded or built from outside the repository lives under one cache folder, keyed by the
# versions that produced it, so that a second run only boots.

HIL_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
HIL_CACHE="${SAFETYD_HIL_CACHE:-${HOME}/.cache/safetyd-hil}"
mkdir -p "${HIL_CACHE}"

hil_log() { echo "[hil $(date +%H:%M:%S)] $*" >&2; }
hil_die() { echo "[hil] ERROR: $*" >&2; exit 1; }

# Run "$@" while holding an exclusive lock on a name inside the cache. Parallel ctest jobs (and other people's
# runs on the same machine) then build each cached artefact once instead of racing on half-written files.
hil_locked() {
  local name="$1"; shift
  (
    flock -w 1800 9 || hil_die "timed out waiting for lock ${name}"
    "$@"
  ) 9>"${HIL_CACHE}/.${name}.lock"
}

# Unmounts every mount point at or below DIR, deepest first.
hil_umount_under() {
  local dir m
  dir="$(readlink -f "$1" 2>/dev/null || echo "$1")"
  for m in $(awk -v d="${dir}" '$2 == d || index($2, d "/") == 1 { print $2 }' /proc/mounts | sort -r); do
    umount -l "${m}" || true
  done
}

# The kernel that linux-image-amd64 points at today. Derived, never hard-coded, so the harness follows Debian's
# security updates. Output: "<abi> <version>", e.g. "6.1.0-58-amd64 6.1.194-1".
hil_kernel_release() {
  local pkg abi ver
  pkg="$(apt-cache depends linux-image-amd64 2>/dev/null |
         sed -n 's/^ *Depends: \(linux-image-[0-9][^ ]*\)$/\1/p' | head -n1)"
  [ -n "${pkg}" ] || hil_die "apt-cache depends linux-image-amd64 names no kernel (run apt-get update?)"
  abi="${pkg#linux-image-}"
  ver="$(apt-cache show --no-all-versions "${pkg}" 2>/dev/null | sed -n 's/^Version: //p' | head -n1)"
  [ -n "${ver}" ] || hil_die "no candidate version for ${pkg}"
  echo "${abi} ${ver}"
}

# Download one Debian package at an exact version into the cache (apt-get download checks its hash).
hil_fetch_deb() {
  local pkg="$1" ver="$2" dir="${HIL_CACHE}/debs"
  mkdir -p "${dir}"
  local f
  f="$(ls "${dir}/${pkg}_${ver//:/%3a}_"*.deb 2>/dev/null | head -n1 || true)"
  if [ -z "${f}" ]; then
    hil_log "downloading ${pkg}=${ver}"
    (cd "${dir}" && apt-get download -qq "${pkg}=${ver}" >/dev/null) || hil_die "apt-get download ${pkg}=${ver} failed"
    f="$(ls "${dir}/${pkg}_${ver//:/%3a}_"*.deb | head -n1)"
  fi
  echo "${f}"
}

# Copies an executable into ROOT at DEST (default: its own path) together with every shared library ldd names and
# the dynamic loader, each at its host path: the guest then runs exactly the host build. Static binaries copy alone.
hil_add_binary() {
  local root="$1" src="$2" dest="${3:-$2}"
  [ -x "${src}" ] || hil_die "not an executable: ${src}"
  install -D -m 0755 "${src}" "${root}${dest}"
  local lib
  # ldd prints "name => /path (addr)" for libraries and "/path (addr)" for the loader; static ELF prints none.
  for lib in $(ldd "${src}" 2>/dev/null | sed -n -e 's/.*=> \(\/[^ ]*\) .*/\1/p' -e 's/^[[:space:]]*\(\/[^ ]*\) (.*/\1/p'); do
    if [ ! -e "${root}${lib}" ]; then
      install -D -m 0755 "$(readlink -f "${lib}")" "${root}${lib}"
    fi
  done
}

# The kernel modules the guest set-up loads (guest/hil-setup.sh), flat in /lib/modules/hil.
HIL_MODULES=(net/can/can.ko net/can/can-raw.ko drivers/net/can/dev/can-dev.ko drivers/net/can/vcan.ko
             fs/configfs/configfs.ko)
hil_add_modules() {
  local root="$1" kdir="$2" abi m
  read -r abi _ <"${kdir}/release"
  mkdir -p "${root}/lib/modules/hil"
  for m in "${HIL_MODULES[@]}"; do
    cp "${kdir}/root/lib/modules/${abi}/kernel/${m}" "${root}/lib/modules/hil/"
  done
  cp "${kdir}/gpio-sim.ko" "${root}/lib/modules/hil/"
}

# Packs ROOT as an uncompressed newc cpio: the kernel unpacks it faster than it would decompress one under TCG.
# Owners become root unless the third argument is "keep-owners" (a debootstrapped root has other system users).
hil_pack_cpio() {
  local root="$1" out="$2" owners=(-R 0:0)
  [ "${3:-}" = keep-owners ] && owners=()
  (cd "${root}" && find . -print0 | LC_ALL=C sort -z | cpio --null -o -H newc --quiet "${owners[@]}") >"${out}.tmp"
  mv "${out}.tmp" "${out}"
}

# Lays out ROOT with Debian 12's merged /usr (/bin, /sbin, /lib, /lib64 are links into /usr). An archive appended
# to the systemd root must use the same links: the kernel's unpacker replaces an existing entry of another type,
# so a real /lib directory in the overlay would delete the base's /lib link and with it /lib/systemd/systemd.
hil_merged_usr_skeleton() {
  local root="$1" d
  mkdir -p "${root}/usr/bin" "${root}/usr/sbin" "${root}/usr/lib" "${root}/usr/lib64"
  for d in bin sbin lib lib64; do ln -sfn "usr/${d}" "${root}/${d}"; done
}

# Boots KERNEL_DIR with INITRD under QEMU/TCG and judges the run. The serial console goes to LOG. Passes only when
# the guest ended QEMU through isa-debug-exit with 0 (status (0<<1)|1 = 1) AND the log holds "RESULT: PASS".
# Writes the verdict (pass, guest-fail, timeout, no-exit-port, no-result-line, qemu-status-N) to LOG's .verdict.
# no_timer_check: under TCG on a loaded host the kernel's IO-APIC timer test can miss its ticks and panic ("IO-APIC +
# timer doesn't work", seen once in session 6 at 0.05 s); the parameter skips that test (kernel-parameters.txt), as
# is usual for virtual machines, whose timer is the emulator's.
#   hil_boot KERNEL_DIR INITRD LOG MEM_MB TIMEOUT_S RDINIT [EXTRA_APPEND]
hil_boot() {
  local kdir="$1" initrd="$2" log="$3" mem="$4" limit="$5" rdinit="$6" extra="${7:-}"
  local kernel="${kdir}/vmlinux"
  [ -f "${kernel}" ] || kernel="${kdir}/bzImage"
  local t0 t1 rc=0
  t0=$(date +%s.%N)
  timeout --kill-after=10 "${limit}" qemu-system-x86_64 -accel tcg -cpu max -smp "${HIL_SMP:-1}" -m "${mem}" \
    -kernel "${kernel}" -initrd "${initrd}" \
    -append "console=ttyS0 panic=-1 no_timer_check rdinit=${rdinit} quiet ${extra}" \
    -nographic -no-reboot -nic none -device isa-debug-exit,iobase=0xf4,iosize=0x04 \
    </dev/null >"${log}" 2>&1 || rc=$?
  t1=$(date +%s.%N)
  HIL_WALL_S=$(awk -v a="${t0}" -v b="${t1}" 'BEGIN { printf "%.2f", b - a }')
  tr -d '\r' <"${log}" >"${log}.tmp" && mv "${log}.tmp" "${log}"
  hil_log "QEMU exit status ${rc}, boot+test wall time ${HIL_WALL_S} s, log ${log}"
  # The verdict file names why a run failed, so the harness self-tests can tell one failure from another.
  local verdict=pass
  case "${rc}" in
    1) ;;
    3) hil_log "guest reported FAIL through isa-debug-exit"; verdict=guest-fail ;;
    124|137) hil_log "timed out after ${limit} s"; verdict=timeout ;;
    0) hil_log "QEMU exited without the debug-exit port (guest panic or reboot)"; verdict=no-exit-port ;;
    *) hil_log "unexpected QEMU status ${rc}"; verdict="qemu-status-${rc}" ;;
  esac
  if ! grep -q '^RESULT: PASS$' "${log}"; then
    hil_log "no 'RESULT: PASS' line on the serial log"
    [ "${verdict}" = pass ] && verdict=no-result-line
  fi
  echo "${verdict}" >"${log%.log}.verdict"
  grep -E '^(CHECK|RESULT)' "${log}" >&2 || true
  [ "${verdict}" = pass ]
}
