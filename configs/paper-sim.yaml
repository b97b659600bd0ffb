# yaml-language-server: $schema=schema.json
# Parameter set "paper-sim" (docs/controller.md decision 6): the simulation model of the paper,
# Tables 1 and 2 as reconstructed in docs/controller.md sections 2.5 and 2.6.
# Labels: FOUND (paper text or a standard form found in public code), INFERRED, CHOSEN (no evidence).

arm:
  note: "Table 1 proposal; all CHOSEN except where marked. True plant; the controller uses hbar times it."
  link_masses: [2.0, 1.5, 1.0]      # kg, CHOSEN (m1 enters only through yaw_inertia)
  link_lengths: [0.40, 0.80, 0.60]  # m, CHOSEN
  yaw_inertia: 0.10                 # kg m^2, CHOSEN
  gravity: 9.8                      # m/s^2
  rotor_inertia: [0.0, 0.0, 0.0]    # CHOSEN: the paper's model has no armature
  friction:
    viscous: [10.0, 8.0, 5.0]       # N m s/rad, CHOSEN (peak D = eta + mu = 40/30/20, FOUND)
    coulomb: [30.0, 22.0, 15.0]     # N m, CHOSEN

model_error:
  hbar: 0.98                        # FOUND: M0 = 0.98 M, C0 = 0.98 C, G0 = 0.98 G

# What runs at 1 kHz (the daemon and the offline `sampled` mode). The reaching-law gains of Table 2 are
# RETUNED (CHOSEN) for sampled execution: with feedback one sample old, the linear-zone gain
# K = mu1 k1 + mu1 k2 f1 / c^(1-b) must keep K * lambda_max(M0^-1) * T well below 1, and M0^-1 reaches
# ~29 1/(kg m^2) along the elbow here, so Table 2's K = 156-298 N m s/rad diverges at 1 kHz.
controller:
  name: ndo-bgftsmc
  rate_hz: 1000                     # FOUND: 1 ms sampling on the platform
  torque_limit: inf                 # CHOSEN: the paper's simulation has no actuator limit
  delay_compensation: true          # CHOSEN (docs/controller.md 8g): predict the one-sample-old reply
  observer:
    kind: momentum                  # CHOSEN (8f): constant per-joint bandwidth; "paper" is eqs. 5-8d
    bandwidth: 150                  # rad/s, CHOSEN (5.5: 200 = rate/5 doubles the D_hat noise here)
    second_stage: true              # CHOSEN (8f)
    velocity_cell: 0.5              # CHOSEN (8h): the replies round to nearest
    position_cell: 0.5
    position_gain: 0.01             # CHOSEN (8l): the position clamp corrects the velocity prior too
    prior_bandwidth: [100, 0, 0]    # rad/s, CHOSEN (5.5): the yaw prior takes a filtered D_hat
    gain: 456                       # FOUND: p = 456 L qd, D_NL = 456 L M0^-1 (kind: paper)
    structure: diagonal             # kind paper: FOUND lower-triangular, CHOSEN diagonal (5.5)
    feedback_delay: 1               # CHOSEN: MIT-mode replies are one sample old
  friction_ff:                      # eq. 8i: as `ndoctl identify friction` finds it on this arm
    coulomb: [30.0, 22.0, 15.0]
    viscous: [10.0, 8.0, 5.0]
    adapt: 1.0                      # CHOSEN (8k): correct the Coulomb mismatch found at each reversal
  gftsm: {alpha: 7, beta: 2, p: 9, o: 5, eps: 1.0e-3}       # CHOSEN (eps: decision 3)
  reaching: {mu1: 0.5, mu2: 0.5, k1: [30, 30, 10], k2: [8, 6, 4], z: 0.5}   # RETUNED for 1 kHz (CHOSEN)
  impfal: {b: 0.5, c: 0.02, d: 1.0, f1: 1.0, f2: 1.0}      # CHOSEN
  lsmc: {lam: 5}                                           # FOUND: L = diag(5,5,5)
  nftsmc: {alpha: 7, beta: 2, gamma: 2, p: 9, q: 5}        # FOUND
  ctpd: {kp: 2500, kd: 100}                                # CHOSEN baseline (omega_n = 50 rad/s, zeta = 1)

# The offline `continuous` mode reproduces the paper's setting (controller inside ode45) with the
# Table 2 reconstruction (docs/controller.md 2.6); these keys replace the ones above in that mode only.
continuous_overrides:
  observer: {kind: paper, structure: lower-triangular}     # FOUND: the paper's observer (eq. 8)
  friction_ff: {coulomb: 0, viscous: 0}                    # the paper has no feed-forward
  reaching: {k1: 30, k2: [80, 60, 40]}                     # CHOSEN (Table 2 proposal: mu1 k2 >= D_bar)
  ctpd: {kp: 400, kd: 40}

# Sampled-mode feedback: the notional paper arm has no real motor; its feedback is quantized like an
# AK80-9 MIT-mode reply (CHOSEN: a representative frame resolution), with no torque clamp (as the paper).
joints:
  - {name: yaw, motor: ak80-9, can_id: 1, reply_id: 0x11}
  - {name: shoulder, motor: ak80-9, can_id: 2, reply_id: 0x12}
  - {name: elbow, motor: ak80-9, can_id: 3, reply_id: 0x13}

scenario:
  duration: 10.0                    # s, FOUND
  q0: [0.5, 0.5, 0.5]               # rad, FOUND ("initial state is not zero"); qd0 = 0
  trajectory: {kind: sinusoid, amplitude: 1.0, omega: 1.0}   # q_d = sin t, INFERRED
  disturbance_step: {time: 1.57, torque: [10.0, 8.0, 5.0]}  # optional explicit step (--disturbance-step)
  clean_step: {time: 3.0, torque: [10.0, 8.0, 5.0]}        # the metric's known external step (5.5)
  plant_rate_hz: 2000               # sampled mode: the stick-slip plant's RK4 rate, CHOSEN: every metric
                                    # within 1 % of the 10 kHz reference (docs/controller.md 3.1)
  continuous_dt: 1.0e-4             # continuous mode: RK4 step with the controller in the RHS
  use_motor_torque_limits: false
