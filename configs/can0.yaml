# yaml-language-server: $schema=schema.json
# A real arm on can0 (1 Mbit/s; see systemd/80-can0.network). Installed as /etc/ndoarm/can0.yaml for
# the unit ndod@can0.service. Review every limit against your arm before the first enable.
extends: platform

bus:
  interface: socketcan
  channel: can0
  bitrate: 1000000
  dbc: ../dbc/platform.dbc   # relative to this file; installed (no ../dbc there): the package's copy

timing:
  pacing: clock
  spin_s: 0.0
  rt:
    sched_fifo_priority: 50     # needs LimitRTPRIO (the unit file sets it)
    mlockall: true              # needs LimitMEMLOCK=infinity
    cpu_affinity: null          # e.g. [3] on an isolated core
    gc_freeze: true
    timer_slack_ns: 1
    required: true              # a missing grant (e.g. no LimitRTPRIO) is an error: no READY, exit 7

safety:
  position_limits: [[-2.8, 2.8], [-1.5, 1.5], [-2.4, 2.4]]   # CHOSEN: inside the arm's hard stops
  velocity_limit: [6, 6, 8]
  acceleration_limit: [40, 40, 60]
  max_missed_replies: 3
  max_reply_age_s: 0.1
  tracking_error_limit: 0.2
  approach_speed: 0.4
  stop_time_s: 0.5

# How each joint's angle is established after a motor power-up (docs/safety.md, "Homing"). An AK80-9's
# single-turn rotor encoder behind its 9:1 gear knows the output angle only modulo 40 deg. `manual`
# until you know your arm: hold it at `pose` (a jig, a marked pose) and run `ndoctl zero --joint J`.
# Once tried by hand: {method: band, band: [lo, hi]} for a joint whose travel is narrower than one period,
# {method: stop, direction: -1, angle: <the stop's angle>, speed: 0.2, torque: 2.0} for one with a stop.
homing:
  joints:
    - {method: manual, pose: 0.0}
    - {method: manual, pose: 0.0}
    - {method: manual, pose: 0.0}

ipc:
  socket: null          # default: $RUNTIME_DIRECTORY/<channel>.sock under systemd (/run/ndod/can0.sock)
  group: null           # e.g. ndoarm: members may command the arm
