#!/usr/bin/env bash
# Boots the systemd-as-PID-1 guest (build-systemd-root.sh) with the HIL checks and judges the run.
#   run-systemd.sh OUT_DIR CHECKS_FILE [--mem MB] [--smp N] [--bin HOST_PATH[:GUEST_PATH]]... [--file HOST_PATH:GUEST_PATH[:MODE]]...
# --bin copies an executable with the shared libraries ldd names (hil_add_binary); --file copies one file.
# --mem sizes the guest (default 1024 MB): the root lives in RAM, so programs with many libraries need more.
# --smp gives the guest N emulated CPUs (default 1); QEMU runs them on N host threads (multi-threaded TCG).
# Leaves OUT_DIR/serial.log (read by the per-check ctest tests) and OUT_DIR/wall_time_s.
set -euo pipefail
source "$(dirname "$0")/lib.sh"
OUT="${1:?usage: run-systemd.sh OUT_DIR CHECKS_FILE [--bin ...] [--file ...]}"
CHECKS="$(readlink -f "${2:?usage: run-systemd.sh OUT_DIR CHECKS_FILE}")"
shift 2
mkdir -p "${OUT}"
rm -f "${OUT}/serial.log" "${OUT}/serial.verdict" "${OUT}/wall_time_s"  # a stale log must never pass a check

bash "${HIL_DIR}/install-hil-deps.sh"
KDIR="$(bash "${HIL_DIR}/fetch-kernel.sh")"
BASE="$(bash "${HIL_DIR}/build-systemd-root.sh")"

ROOT="${OUT}/overlay"
rm -rf "${ROOT}"
hil_merged_usr_skeleton "${ROOT}"
mkdir -p "${ROOT}/etc/hil" "${ROOT}/usr/lib/hil" "${ROOT}/etc/systemd/system/multi-user.target.wants"
hil_add_modules "${ROOT}" "${KDIR}"
install -m 0755 "${HIL_DIR}/guest/hil-checks.sh" "${ROOT}/usr/lib/hil/hil-checks.sh"
install -m 0755 "${HIL_DIR}/guest/hil-setup.sh" "${ROOT}/usr/bin/hil-setup.sh"
install -m 0755 "${HIL_DIR}/guest/hil-until" "${HIL_DIR}/guest/hil-safetyd.sh" "${HIL_DIR}/guest/hil-gpio.sh" \
  "${HIL_DIR}/guest/hil-scene" "${ROOT}/usr/bin/"
install -m 0644 "${CHECKS}" "${ROOT}/etc/hil/checks"
install -m 0644 "${HIL_DIR}/guest/hil-checks.service" "${HIL_DIR}/guest/hil-fail.service" \
  "${HIL_DIR}/guest/hil-watchdog-demo.service" "${HIL_DIR}/guest/hil-armsim.service" "${ROOT}/etc/systemd/system/"
ln -s ../hil-checks.service "${ROOT}/etc/systemd/system/multi-user.target.wants/hil-checks.service"

MEM=1024
while [ $# -gt 0 ]; do
  case "$1" in
    --mem) MEM="$2"; shift 2 ;;
    --smp) export HIL_SMP="$2"; shift 2 ;;
    --bin)
      src="${2%%:*}"; dst="${2#*:}"; [ "${dst}" = "$2" ] && dst="${src}"
      hil_add_binary "${ROOT}" "$(readlink -f "${src}")" "${dst}"; shift 2 ;;
    --file)
      IFS=: read -r src dst mode <<<"$2"
      install -D -m "${mode:-0644}" "${src}" "${ROOT}${dst}"; shift 2 ;;
    *) hil_die "unknown argument $1" ;;
  esac
done
# hil_probe is always there: it reports the result.
[ -x "${ROOT}/usr/bin/hil_probe" ] || hil_die "pass --bin <hil_probe>:/usr/bin/hil_probe"

hil_pack_cpio "${ROOT}" "${OUT}/overlay.cpio"
cat "${BASE}" "${OUT}/overlay.cpio" >"${OUT}/initramfs.cpio"
rm -f "${OUT}/overlay.cpio"

status=0
hil_boot "${KDIR}" "${OUT}/initramfs.cpio" "${OUT}/serial.log" "${MEM}" "${SAFETYD_HIL_BOOT_TIMEOUT:-600}" \
  /lib/systemd/systemd "systemd.show_status=error" || status=$?
echo "${HIL_WALL_S}" >"${OUT}/wall_time_s"
rm -f "${OUT}/initramfs.cpio"  # 100+ MB; rebuilt in a second from the cache
echo "HIL systemd boot+test wall time: ${HIL_WALL_S} s (serial log: ${OUT}/serial.log)"
exit "${status}"
