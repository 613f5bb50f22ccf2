# Application 1 (§22.4.1), the loop-period study of Fig. 22.6: diagrams/path_following.yaml with
# a control period of 150 ms instead of 1 ms (the paper's loop took ~150 ms with the Optotrak in
# it, ~40 ms without). The surgeon's input and the fixtures' lines are updated once per period,
# so at the sharp turns the tip runs further along the old tangent before the new one is used.
# Everything else is the same as diagrams/path_following.yaml (a test checks it).
#   vf-drake simulate diagrams/path_following_150ms.yaml --plant dynamic --trials 5 --metrics m.json
description: Path following, Steady Hand, 150 ms control period (Fig. 22.6 study)
robot:
  model: package://vf_drake/steady_hand/steady_hand.sdf
  base_pose: {translation: [0.0, 0.0, 0.0]}
tool:
  model: package://vf_drake/tools/straight_tool.sdf
  body: tool
phantoms:
  plate:
    model: package://vf_drake/phantoms/flat_plate.sdf
    pose: {translation: [0.0, 0.0, 0.28]}   # its surface at z = 0.29 m, where the tip starts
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
control_period: 0.15
plant: {mode: dynamic, time_step: 0.001}
duration: 15.0
seed: 0
trials: 1
