#!/usr/bin/env bash
# make hil: tests/hil on a real SocketCAN bus. Natively when vcan0 exists (a robot PC, or a laptop after
# `sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0`); otherwise
# inside a throw-away qemu guest with Debian's stock kernel (tools/vcan-guest.sh installs qemu and the
# kernel package from Debian's archive as needed, idempotently).
#
#   tools/hil.sh [ARGS]          the gate (`make hil`, part of `make test`): each behaviour over the bus once
#   tools/hil.sh --full [ARGS]   the experiments (`make hil-full`): tests marked `full`, e.g. the laws compared on
#                         the whole paper trajectory; the table lands in out/hil-full/results.md
#   ARGS go to pytest instead of tests/hil (e.g. tests/hil/test_hil_platform.py to run one module)
set -uo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
SUITE=gate
MARK="not full"
BOUND=3000  # s: the gate took 17-20 min under TCG here; CI machines have run 1.5x slower; CI allows 90 min
if [ "${1:-}" = "--full" ]; then SUITE=full; MARK="full"; BOUND=4400; shift; fi
EXTRA=("$@")
[ ${#EXTRA[@]} -gt 0 ] || EXTRA=(tests/hil)
NDOARM_COMMIT=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
export NDOARM_COMMIT
ARGS=(-m pytest -v -s -p no:cacheprovider -rs --durations=0 --basetemp=out/hil-$SUITE)
t0=$(date +%s)
rm -rf "out/hil-$SUITE" && mkdir -p out  # pytest's --basetemp: the last run's process logs stay there
if [ -e /sys/class/net/vcan0 ]; then
  echo "HIL ($SUITE): native vcan0 on $(uname -r)"
  "$PY" "${ARGS[@]}" -m "$MARK" "${EXTRA[@]}"
  rc=$?
else
  echo "HIL: no vcan0 on this kernel; running tests/hil inside a qemu guest (tools/vcan-guest.sh)"
  [ "$(id -u)" = 0 ] || { echo "HIL: the qemu route needs root (apt-get, qemu); run as root or create vcan0" >&2; exit 2; }
  # the guest sees this tree read-only: without byte code cached here every process it starts compiles the
  # package again (seconds each under TCG; PYTHONDONTWRITEBYTECODE may have kept the unit run from caching)
  "$PY" -m compileall -q src || exit 2
  # the guest's view of this tree takes no writes home: results go to the guest's shared out/ and back
  GOUT="${VMCAN:-${XDG_CACHE_HOME:-$HOME/.cache}/vcan-guest}/out/hil-$SUITE"
  rm -rf "$GOUT" && mkdir -p "$GOUT"
  VM_TIMEOUT=${VM_TIMEOUT:-$BOUND} bash tools/vcan-guest.sh -- sh -c \
    "echo \"HIL guest ($SUITE): accel=\$VMCAN_ACCEL kernel=\$(uname -r)\"; export VMCAN_ACCEL NDOARM_COMMIT=$NDOARM_COMMIT NDOARM_HIL_OUT=$GOUT; exec $PY ${ARGS[*]} -m '$MARK' ${EXTRA[*]}"
  rc=$?
  mkdir -p "out/hil-$SUITE" && cp -r "$GOUT"/. "out/hil-$SUITE"/ 2>/dev/null
fi
echo "HIL ($SUITE): exit $rc after $(( $(date +%s) - t0 )) s"
[ "$SUITE" = gate ] && bash tools/hil-full-due.sh
exit $rc
