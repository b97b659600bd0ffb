# yaml-language-server: $schema=schema.json
# The embedded default: ndod with the simulated arm inside its own process on python-can's `virtual`
# bus. No root, no vcan, no hardware. The arm, motors and gains are the platform's.
# Pacing: `replies` (each cycle waits for the simulated motors' answers; the arm advances in lockstep),
# throttled to real time, so a shared machine that freezes for a moment changes nothing measured.
extends: platform

bus:
  interface: virtual
  channel: ndoarm-sim
  bitrate: 1000000
  dbc: ../dbc/platform.dbc

timing:
  pacing: replies
  throttle: true
  replies_timeout_s: 0.5
  rt: {sched_fifo_priority: null, mlockall: false, cpu_affinity: null, gc_freeze: true, timer_slack_ns: 1}

safety:
  position_limits: [[-3.0, 3.0], [-1.7, 1.7], [-2.6, 2.6]]
  velocity_limit: [10, 10, 10]
  tracking_error_limit: 0.3
  approach_speed: 1.0

ipc:
  socket: null          # default: $XDG_RUNTIME_DIR/ndod/ndoarm-sim.sock (or /run/ndod/ as root)

sim:
  embedded: true
  pace: lockstep
  q0: [0.0, -1.5707963, 0.0]      # hanging at rest: where a disabled arm ends up
  command_timeout_s: 0.05
