# Application 1 (§22.4.1): path following on the Steady Hand robot — the paper's femur cutting.
# The tool tip follows C1, a 5th-degree b-spline through points digitised every 2 mm on five
# line segments drawn on a flat plate (turns of 90° and 135°); a shaft point 50 mm up the tool
# follows C2 = C1 + 50 mm along the plate's normal, so the tool stays perpendicular to the plate.
# VF3 at each tick's closest point and tangent, ε3 = 0.1 mm; VF2 holds the tool along the normal
# within the 0.23° the two VF3 allow across the path (they leave it free along it). The paper: 0.32 ± 0.19 mm (Optotrak,
# five trials, ~150 ms loop). Loop-period study: path_following_40ms.yaml, path_following_150ms.yaml.
description: Path following along a b-spline (VF3 on tip and shaft, VF2 upright), Steady Hand, paper §22.4.1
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
control_period: 0.001
plant: {mode: dynamic, time_step: 0.001}
duration: 15.0
seed: 0
trials: 1
