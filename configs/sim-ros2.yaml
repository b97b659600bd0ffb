# yaml-language-server: $schema=schema.json
# The embedded simulated arm on a ROS 2 system and in Foxglove (docs/ros2.md):
# `ndod --config configs/sim-ros2.yaml`.
# ndod publishes /joint_states and /diagnostics, takes /joint_commands (streamed setpoints) and
# /ndod/joint_trajectory, and offers std_srvs/Trigger services under /ndod, over DDS on this host only
# (lo, unicast discovery, no multicast): a ROS 2 node on this host with the same domain and a Cyclone
# DDS configured for lo (docs/ros2.md) sees it.
extends: sim

ros2:
  commands: true        # take commands over DDS: any process on this host may then drive the arm
  domain_id: 0
  interface: lo
  peers: [127.0.0.1]
  rate_hz: 250

foxglove:               # the arm live in Foxglove: open ws://127.0.0.1:8765, then configs/foxglove-layout.json
  port: 8765
  rate_hz: 50
