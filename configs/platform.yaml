# yaml-language-server: $schema=schema.json
# Parameter set "platform" (docs/controller.md decision 6): the paper's physical arm (link masses and
# lengths FOUND) driven by quasi-direct-drive MIT-mode joint motors whose reflected rotor inertia,
# friction and torque limits are CHOSEN to be those of a realistic AK80-9 / DM-J4310-class motor.
# Gains are RETUNED for 1 kHz on this arm (CHOSEN, stated as such): the paper's observer gain 456 gives
# D_NL eigenvalues up to ~1e5 1/s here, which only an L-stable discretization survives, and its
# sliding-mode gains are sized for 40 N m disturbances on a 1.5 kg arm.

arm:
  note: "Physical 3-DOF platform of the paper; masses and lengths FOUND, the rest CHOSEN."
  link_masses: [0.20, 0.52, 0.10]    # kg, FOUND
  link_lengths: [0.080, 0.190, 0.140]  # m, FOUND
  yaw_inertia: 1.0e-4                # kg m^2, CHOSEN: link 1 about its axis (0.2 kg, ~30 mm radius)
  gravity: 9.81
  rotor_inertia: [4.9e-3, 4.9e-3, 2.5e-3]  # kg m^2 reflected, CHOSEN: AK80-9 (60.7 g cm^2 x 9^2) / DM-J4310-class
  friction:
    viscous: [0.05, 0.05, 0.03]      # N m s/rad, CHOSEN (QDD joint)
    coulomb: [0.20, 0.20, 0.10]      # N m, CHOSEN (QDD joint)

model_error:
  hbar: 0.98                         # FOUND

controller:
  name: ndo-bgftsmc
  rate_hz: 1000                      # FOUND
  torque_limit: [18.0, 18.0, 7.0]    # N m: the motors' peak torque (motor table)
  delay_compensation: true           # CHOSEN (docs/controller.md 8g)
  observer:
    kind: momentum                   # CHOSEN (8f); "paper" is eqs. 5-8d with the gain below
    bandwidth: [130, 150, 150]       # rad/s, CHOSEN (5.5: the yaw joint lower for a quiet hold)
    second_stage: true
    velocity_cell: 0.5               # CHOSEN (8h)
    position_cell: 0.5
    position_gain: 0.01              # CHOSEN (8l): the position clamp corrects the velocity prior too
    prior_bandwidth: [100, 0, 0]     # rad/s, CHOSEN (5.5): the yaw prior takes a filtered D_hat
    gain: 1.5                        # kind paper, RETUNED (CHOSEN): D_NL eigenvalues ~1e2..1e3 1/s
    structure: diagonal              # kind paper (5.5)
  contact:                           # eq. 8j (docs/controller.md 5.5): off until friction is identified
    enabled: false
    threshold: [0.03, 0.1, 0.02]     # N m, CHOSEN: ~45 % of a contact of 20 % of the peak torque
    cycles: 3
    baseline_s: 0.25
    noise_k: 5                       # CHOSEN (8j): the threshold's floor, in rms of the residual's own noise
    noise_s: 5.0
    reaction: fault                  # or stop: hold the measured pose
  friction_ff:                       # eq. 8i: as `ndoctl identify friction` finds it (docs/controller.md 5.6)
    coulomb: [0.20, 0.20, 0.10]
    viscous: [0.05, 0.05, 0.03]
    adapt: 1.0                      # CHOSEN (8k): correct the Coulomb mismatch found at each reversal
  gftsm: {alpha: 7, beta: 2, p: 9, o: 5, eps: 1.0e-3}
  reaching: {mu1: 0.5, mu2: 0.5, k1: [0.3, 0.3, 0.1], k2: [0.6, 0.6, 0.3], z: 0.5}  # RETUNED (CHOSEN)
  impfal: {b: 0.5, c: 0.02, d: 1.0, f1: 1.0, f2: 1.0}
  lsmc: {lam: 5}
  nftsmc: {alpha: 7, beta: 2, gamma: 2, p: 9, q: 5}
  ctpd: {kp: 400, kd: 40}

# The offline `continuous` mode runs the paper's observer without feed-forward (eq. 8).
continuous_overrides:
  observer: {kind: paper, structure: lower-triangular}
  friction_ff: {coulomb: 0, viscous: 0}

# CAN ids: command id = the motor's id; reply_id = the master id it answers on, set per motor (Katz
# firmware: CAN_MASTER; Damiao: MST_ID, default can_id + 0x10). Motors left on a shared master id
# (default 0) also work: their replies are told apart by the motor-id byte.
joints:
  - {name: yaw, motor: ak80-9, can_id: 1, reply_id: 0x11, direction: 1, zero_offset: 0.0, gear_ratio: 1.0}
  - {name: shoulder, motor: ak80-9, can_id: 2, reply_id: 0x12, direction: 1, zero_offset: 0.0, gear_ratio: 1.0}
  - {name: elbow, motor: dm-j4310, can_id: 3, reply_id: 0x13, direction: 1, zero_offset: 0.0, gear_ratio: 1.0}

scenario:
  duration: 10.0
  q0: [0.5, 0.5, 0.5]
  trajectory: {kind: sinusoid, amplitude: 1.0, omega: 1.0}
  disturbance_step: {time: 1.57, torque: [0.3, 0.3, 0.1]}
  clean_step: {time: 3.0, torque: [0.3, 0.3, 0.1]}
  plant_rate_hz: 2000              # CHOSEN: the stick-slip plant at 2 kHz (docs/controller.md 3.1)
  continuous_dt: 1.0e-4
  use_motor_torque_limits: true
