# The free-hand baseline of Table 22.1 for suturing.yaml (§22.4.3): the same scene, start,
# simulated surgeon (tremor, drift, aim error, wobble) and substeps, but no virtual fixtures —
# the hand's motion reaches the needle unchanged (FollowInput on the tip). The substeps'
# goals stand for the surgeon's own judgement of when each is done (the same thresholds).
# Free-hand, holding the tip within 0.05 mm through the tremor takes longer: 20 s per trial.
description: Suturing free-hand baseline (no fixtures, same surgeon), Steady Hand, paper Table 22.1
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
  manual: true               # no fixtures: the free-hand baseline of Table 22.1
control_period: 0.001
plant: {mode: dynamic, time_step: 0.001}
duration: 20.0
seed: 0
trials: 1
