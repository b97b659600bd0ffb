# yaml-language-server: $schema=schema.json
# ndod on a virtual SocketCAN bus (vcan0) with ndo-simarm as a separate process on the same bus:
#   sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set vcan0 up
#   ndo-simarm --config configs/vcan.yaml --pace lockstep &
#   ndod --config configs/vcan.yaml
extends: platform

bus:
  interface: socketcan
  channel: vcan0
  bitrate: 1000000
  dbc: ../dbc/platform.dbc

timing:
  pacing: replies       # deterministic against a lockstep ndo-simarm; use clock with --pace realtime
  throttle: true
  replies_timeout_s: 0.5
  rt: {sched_fifo_priority: null, mlockall: false, gc_freeze: true, timer_slack_ns: 1}

safety:
  position_limits: [[-3.0, 3.0], [-1.7, 1.7], [-2.6, 2.6]]

sim:
  pace: lockstep
  q0: [0.0, -1.5707963, 0.0]      # hanging at rest: where a disabled arm ends up
