# Application 1 (§22.4.1) on the 7-DoF serial arm (iiwa-14 kinematics): the same path-following
# task as diagrams/path_following.yaml — the tip on C1, a shaft point 50 mm up the tool on
# C2 = C1 + 50 mm along the plate's normal (VF3 on each, ε3 = 0.1 mm; VF2 keeps the tool along
# the normal, and the tip slows at the turns) — on a robot with no
# Cartesian stage: every motion of the tip is a combination of seven revolute joints.
#   vf-drake simulate diagrams/path_following_serial_arm.yaml --plant dynamic --trials 5 --metrics m.json
description: Path following along a b-spline (VF3 on tip and shaft, VF2 upright), 7-DoF serial arm
robot:
  model: package://vf_drake/serial_arm/serial_arm.sdf
  base_pose: {translation: [0.0, 0.0, 0.0]}
  # q = 0 is straight up (singular). The start is bent and well conditioned (elbow at −94°,
  # wrist at 65°; σ_min of the tip's 6×7 Jacobian 0.23): the configuration nearest
  # [0.2, 0.6, 0.1, −1.4, 0.1, 1.1, 0.3] with the tip at (0.50, 0.10, 0.30) m and the tool
  # pointing straight down (Drake's InverseKinematics).
  initial_positions:
    joint_1: 0.169991976
    joint_2: 0.35694357
    joint_3: 0.0350335751
    joint_4: -1.64623105
    joint_5: -0.0134751792
    joint_6: 1.1386602
    joint_7: 0.3
tool:
  model: package://vf_drake/tools/straight_tool.sdf
  body: tool
phantoms:
  plate:
    model: package://vf_drake/phantoms/flat_plate.sdf
    pose: {translation: [0.50, 0.10, 0.29]}   # its surface at the tip, z = 0.30 m
task_frames:
  - {name: tool_tip, frame: tool_tip}
  - {name: tool_shaft, frame: tool_shaft}   # 50 mm above the tip
task: !PathFollowingTask
  tip_frame: tool_tip
  shaft_frame: tool_shaft
  plane_frame: surface
  vertices:                       # [x, y] in the plate's surface frame (m); the tip starts at the first
    - [0.000, 0.000]
    - [0.016, 0.000]
    - [0.016, 0.012]
    - [0.004, 0.012]
    - [0.013, 0.021]
    - [0.000, 0.021]
  sample_spacing: 0.002           # digitiser samples every 2 mm, corners included
  degree: 5
  shaft_offset: 0.05
  tolerance: 1.0e-4               # ε3 = 0.1 mm
  push_speed: 0.005               # the surgeon pushes at 5 mm/s along the tangent
  stop_distance: 0.002            # the surgeon slows down over the last 2 mm
  end_threshold: 5.0e-4           # then, 0.5 mm from the end, the tool is held there (VF1)
  turn_window: 0.003
  upright: true                   # VF2 also keeps the tool along the normal (false: no VF2)
  turn_acceleration: 1.0          # the tip slows at turns: ≤ 1 m/s² (.inf: no cap)
surgeon:
  wobble: 0.3                     # lateral wobble, 30 % of the push speed, at 0.5 Hz
  wobble_hz: 0.5
  tremor_amplitude: 5.0e-5        # 50 µm RMS, 8–12 Hz
control_period: 0.001
# The arm's iiwa-like links need a stiff joint servo in the dynamic plant: with the default
# revolute gains (2e3 N·m/rad, 40 N·m·s/rad) the joints resonate near 7 Hz, in the tremor band,
# and the tip wanders 0.1 mm on average off the path (0.44 mm at worst); these gains (those of
# an industrial position servo, as in virtual_rcm_serial_arm.yaml) track the command.
plant: {mode: dynamic, time_step: 0.001, pd: {revolute_kp: 2.0e5, revolute_kd: 2.0e3}}
duration: 15.0
seed: 0
trials: 1
