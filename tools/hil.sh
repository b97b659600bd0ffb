#!/usr/bin/env bash
# make hil: tests/hil on a real SocketCAN bus. Natively when vcan0 exists (a robot PC, or a laptop after
# `sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0`); otherwise
# inside a throw-away qemu guest with Debian's stock kernel (tools/vcan-guest.sh installs qemu and the
# kernel package from Debian's archive as needed, idempotently).
set -uo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
ARGS=(-m pytest tests/hil -v -s -p no:cacheprovider -rs --basetemp=out/hil)  # process logs stay in out/hil
t0=$(date +%s)
rm -rf out/hil && mkdir -p out  # pytest's --basetemp: the process logs of the last run stay there
if [ -e /sys/class/net/vcan0 ]; then
  echo "HIL: native vcan0 on $(uname -r)"
  "$PY" "${ARGS[@]}"
  rc=$?
else
  echo "HIL: no vcan0 on this kernel; running tests/hil inside a qemu guest (tools/vcan-guest.sh)"
  [ "$(id -u)" = 0 ] || { echo "HIL: the qemu route needs root (apt-get, qemu); run as root or create vcan0" >&2; exit 2; }
  # the guest sees this tree read-only: without byte code cached here every process it starts compiles the
  # package again (seconds each under TCG; PYTHONDONTWRITEBYTECODE may have kept the unit run from caching)
  "$PY" -m compileall -q src || exit 2
  # the whole run's bound: the suite took 29-34 min under TCG here, the last CI run 1.5x that; CI allows 90 min
  VM_TIMEOUT=${VM_TIMEOUT:-4400} bash tools/vcan-guest.sh -- sh -c \
    "echo \"HIL guest: accel=\$VMCAN_ACCEL kernel=\$(uname -r)\"; export VMCAN_ACCEL; exec $PY ${ARGS[*]}"
  rc=$?
fi
echo "HIL: exit $rc after $(( $(date +%s) - t0 )) s"
exit $rc
