# Anatomy-based constraints (§22.5, the paper's refs 32–33): sinus surgery on the Steady Hand.
# The tool tip follows the centreline of a narrow, curved nasal passage (the generated phantom
# models/phantoms/sinus_passage.sdf: 72 mm long, 10–14 mm wide, bending 20°) while its shaft is
# kept at least 0.5 mm from the passage walls (KeepClear: SceneGraph geometry, 84 convex wall
# pieces, each tick). The surgeon pushes the tip at 5 mm/s, aims the shaft through the nostril
# and levers it sideways by up to 6° — into the walls, were they not kept clear.
#   vf-drake simulate diagrams/sinus_path.yaml --plant dynamic --trials 5 --metrics m.json
# Targets (five trials): penetration max ≤ 0.01 mm; tip_path_error mean ≤ 0.1 mm.
description: Sinus passage path following, shaft kept clear of the walls (KeepClear), Steady Hand
robot:
  model: package://vf_drake/steady_hand/steady_hand.sdf
  base_pose: {translation: [0.0, 0.0, 0.0]}
tool:
  model: package://vf_drake/tools/straight_tool.sdf
  body: tool
phantoms:
  sinus:
    model: package://vf_drake/phantoms/sinus_passage.sdf
    # The path's first frame (path_00, 4 mm inside the nostril) at the tip at q = 0:
    # (0, 0, 0.29) m in world, the tool pointing down the passage.
    pose: {translation: [-3.99972611e-05, -2.27875699e-05, 0.2211256518]}
task_frames:
  - {name: tool_tip, frame: tool_tip}
task: !SinusPathTask
  tip_frame: tool_tip
  path_prefix: path_              # the phantom's centreline frames path_00 … path_15
  entry_frame: nostril
  degree: 5
  tolerance: 5.0e-5               # ε3 of the tip on the path: 0.05 mm
  push_speed: 0.005               # 5 mm/s along the path
  stop_distance: 0.002
  end_threshold: 5.0e-4           # 0.5 mm from the end the tip is held there (VF1)
  aim_gain: 2.0                   # 1/s toward the line from the nostril to the tip
  sway_deg: 6.0                   # the hand levers the shaft sideways by up to 6° …
  sway_hz: 0.25                   # … every 4 s
  shaft_bodies: [tool]            # the tool's shaft capsule and handle
  wall_bodies: [sinus_passage]    # the phantom's convex wall and face pieces
  min_distance: 5.0e-4            # d_min = 0.5 mm
  influence_distance: 1.0e-3      # pairs within 1 mm become rows
  max_pairs: 8
  # A damped approach to d_min (each step closes at most h/τ of the gap): the dynamic robot's
  # servo lag then no longer carries the shaft into the margin. Five trials: each one's closest
  # 0.510 ± 0.004 mm from the walls, never inside d_min (10 ms: 0.010 mm inside; a hard stop,
  # approach_time: 0, 0.049 mm); pushed at 50 mm/s, 0.002 mm inside on 6 of 70 005 ticks
  # (10 ms: 0.021 mm).
  approach_time: 0.03
  keep_clear: true
surgeon:
  wobble: 0.3
  wobble_hz: 0.5
  tremor_amplitude: 5.0e-5        # 50 µm RMS, 8–12 Hz
control_period: 0.001
plant: {mode: dynamic, time_step: 0.001}
duration: 14.0
seed: 0
trials: 1
