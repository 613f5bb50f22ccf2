# Application 2 (§22.4.2) on a robot without a mechanical RCM: the 7-DoF serial arm (iiwa-14
# kinematics). The RCM exists only in software: VF1 holds the tip on P_t while the VF4 cone
# holds the tool axis at 15° around d_a. Same settings as diagrams/virtual_rcm.yaml.
#   vf-drake simulate diagrams/virtual_rcm_serial_arm.yaml --plant dynamic --trials 5 --metrics m.json
description: Virtual RCM (VF1 + VF4 cone), 7-DoF serial arm (software RCM only)
robot:
  model: package://vf_drake/serial_arm/serial_arm.sdf
  base_pose: {translation: [0.0, 0.0, 0.0]}
  # q = 0 is straight up (singular). The start is bent and well conditioned (elbow at
  # −86°, wrist at 69°; σ_min of the tip's 6×7 Jacobian stays ≥ 0.19 around the whole cone),
  # with the tool pointing down on the cone and its tip at P_t (task.start: on_cone): the
  # configuration nearest [0, 0.7, 0, −1.4, 0, 1.0, 0] there, from
  # vf_drake.tasks.virtual_rcm.start_positions_on_cone.
  initial_positions:
    joint_1: 0.0382522178
    joint_2: 0.456458781
    joint_3: -0.00750197001
    joint_4: -1.50313567
    joint_5: -0.0642678547
    joint_6: 1.2021152
    joint_7: 0.0
tool:
  model: package://vf_drake/tools/straight_tool.sdf
  body: tool
phantoms:
  skin:
    model: package://vf_drake/phantoms/skin_block.sdf
    pose: {translation: [0.55, 0.0, 0.25]}   # its port at the pivot
task_frames:
  - {name: tool_tip, frame: tool_tip}
task: !VirtualRcmTask
  tip_frame: tool_tip
  pivot: [0.55, 0.0, 0.30]        # P_t (m) in world, 0.55 m in front of the arm's base
  pivot_frame: ""
  direction: [0.0, 0.2, -1.0]
  cone_angle_deg: 15
  tolerance: 1.0e-4
  tolerance_deg: 0.2
  sweep_period: 8.0
  start: on_cone
control_period: 0.001
# The arm's iiwa-like links need a stiff joint servo in the dynamic plant (the controller
# commands q + Δq and Δq/h, so the servo's velocity loop, kd / link inertia, must be fast against
# 1/h): with the default revolute gains (2e3 N·m/rad, 40 N·m·s/rad) the inertial torques of the
# sweep leave 0.27 mm of mean pivot error, with these about 1 µm. Torques stay within the
# model's effort limits, which Drake applies to the PD actuators.
plant: {mode: dynamic, time_step: 0.001, pd: {revolute_kp: 2.0e5, revolute_kd: 1.0e4}}
duration: 10.0
seed: 0
trials: 1
