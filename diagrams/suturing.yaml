# Application 3 (§22.4.3): suturing with a circular needle on the Steady Hand robot — the
# align and bite steps in five substeps, switched by the sequencer when each substep's goal
# errors fall below their thresholds. A 3/8-circle 30 mm needle (r = 12.73 mm); entry and
# exit 13.5 mm apart across the wound. Tolerances 0.5 mm and 0.25°, as in the paper.
#
# The awkward angle: the tissue pad's surface is tilted 60° from horizontal, its wound line
# running up the slope. For the bite the needle plane must hold the surface normal and the
# entry–exit line, so the tool axis (the needle plane's normal) must lie along the wound line,
# 30° from vertical: a free hand holding the needle holder there has its wrist turned far over.
description: Suturing, align and bite (VF1-VF4, five substeps), Steady Hand, paper §22.4.3
robot:
  model: package://vf_drake/steady_hand/steady_hand.sdf
  base_pose: {translation: [0.0, 0.0, 0.0]}
  # The start: the needle tip 15 mm from the entry point, up and to the side of it; its
  # tangent 40° off the surface normal, and the needle plane 25° off the entry–exit line once
  # the tangent is aligned (found by inverse kinematics; see tests/test_suturing.py).
  initial_positions:
    stage_x: 0.009457
    stage_y: 0.002598
    stage_z: -0.002548
    rcm_a: 0.032426
    rcm_b: 0.270449
    tool_roll: -0.677443
    tool_insertion: 0.00223
tool:
  model: package://vf_drake/tools/needle_holder.sdf
  body: needle_holder
phantoms:
  tissue:
    model: package://vf_drake/phantoms/tissue_pad.sdf
    # Surface 60° from horizontal, its x axis (the wound line) pointing down the slope; the
    # surface centre is where the needle centre is 20 mm below the RCM at rcm_a = 30°.
    pose:
      translation: [0.0, -0.01234, 0.269782]
      rotation: !Rpy {deg: [0.0, 60.0, 90.0]}
task_frames:
  - {name: needle_tip, frame: needle_tip}        # axis: the tip tangent
  - {name: needle_center, frame: needle_center}  # axis: the needle plane's normal
task: !SuturingTask
  tip_frame: needle_tip
  center_frame: needle_center
  entry_frame: entry
  exit_frame: exit
  tolerance: 5.0e-4          # ε = 0.5 mm
  tolerance_deg: 0.25        # ε = 0.25°
  goal_tolerance: 5.0e-5     # a positional substep ends within 0.05 mm of its target
  goal_tolerance_deg: 0.25   # an angular substep ends within 0.25°
  penetration_depth: 3.0e-4  # substep 3 pushes the tip 0.3 mm into the tissue
  manual: false
control_period: 0.001
plant: {mode: dynamic, time_step: 0.001}
duration: 14.0
seed: 0
trials: 1
