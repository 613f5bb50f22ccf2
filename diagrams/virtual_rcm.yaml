# Application 2 (§22.4.2): a virtual remote centre of motion on the Steady Hand robot.
# The tip pivots on P_t, 10 mm below the robot's mechanical RCM, while the surgeon sweeps the
# shaft around d_a at 15°. Tolerances 0.1 mm and 0.2°, as in the paper.
description: Virtual RCM (VF1 + VF4 cone), Steady Hand robot, paper §22.4.2
robot:
  model: package://vf_drake/steady_hand/steady_hand.sdf
  base_pose: {translation: [0.0, 0.0, 0.0]}
tool:
  model: package://vf_drake/tools/straight_tool.sdf
  body: tool
phantoms:
  skin:
    model: package://vf_drake/phantoms/skin_block.sdf
    pose: {translation: [0.0, 0.0, 0.24]}   # its port at the pivot, 0.29 m above the base
task_frames:
  - {name: tool_tip, frame: tool_tip}
task: !VirtualRcmTask
  tip_frame: tool_tip
  pivot: [0.0, 0.0, -0.010]       # P_t (m) in the robot's rcm frame
  pivot_frame: rcm
  direction: [0.0, 0.2, -1.0]     # the paper's d_a = [0, -0.2, 1], for our tool axis (toward the tip)
  cone_angle_deg: 15
  tolerance: 1.0e-4               # 0.1 mm
  tolerance_deg: 0.2
  sweep_period: 8.0               # s per revolution
control_period: 0.001
plant: {mode: kinematic, time_step: 0.001}
duration: 10.0
seed: 0
trials: 1
