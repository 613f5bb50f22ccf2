# Application 2 (§22.4.2): a virtual remote centre of motion on the Steady Hand robot.
# The tip pivots on P_t, 10 mm below the robot's mechanical RCM, while the surgeon sweeps the
# shaft around d_a at 15°. Tolerances 0.1 mm and 0.2°, as in the paper.
# Targets (issue 6) are measured with:
#   vf-drake simulate diagrams/virtual_rcm.yaml --plant dynamic --trials 5 --metrics m.json
description: Virtual RCM (VF1 + VF4 cone), Steady Hand robot, paper §22.4.2
robot:
  model: package://vf_drake/steady_hand/steady_hand.sdf
  base_pose: {translation: [0.0, 0.0, 0.0]}
  # The tool starts on the cone with its tip at P_t (task.start: on_cone): the configuration
  # nearest q = 0 there, from vf_drake.tasks.virtual_rcm.start_positions_on_cone. At q = 0 the
  # tool is vertical, 3.69° off the cone; the stage shifts 0.64 mm so the tip stays on P_t.
  initial_positions:
    stage_y: 0.00064292969
    stage_z: -3.1019327e-05
    rcm_a: -0.064403828
    tool_insertion: -1.03086012e-05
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
  # P_t (m) in the robot's base: 10 mm below the mechanical RCM (0.30 m above the base at
  # q = 0). Not in the rcm frame itself: it rides on the stage, which moves during the sweep.
  pivot: [0.0, 0.0, 0.29]
  pivot_frame: base
  direction: [0.0, 0.2, -1.0]     # the paper's d_a = [0, -0.2, 1], for our tool axis (toward the tip)
  cone_angle_deg: 15
  tolerance: 1.0e-4               # 0.1 mm
  tolerance_deg: 0.2
  sweep_period: 8.0               # s per revolution: 1.25 revolutions in 10 s
  start: on_cone
control_period: 0.001
# The dynamic plant (MultibodyPlant and PD servo), on which the targets are measured;
# --plant kinematic for a robot that follows each command exactly.
plant: {mode: dynamic, time_step: 0.001}
duration: 10.0
seed: 0
trials: 1
