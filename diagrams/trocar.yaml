# The trocar form of the virtual RCM used in laparoscopy, on the 7-DoF serial arm (no
# mechanical RCM): the shaft must pass through the skin block's port within 0.1 mm while the
# surgeon steers the tip through a figure-eight inside the body.
#   vf-drake simulate diagrams/trocar.yaml --plant dynamic --trials 5 --metrics m.json
description: Trocar (port on the shaft within 0.1 mm, tip steered freely), 7-DoF serial arm
robot:
  model: package://vf_drake/serial_arm/serial_arm.sdf
  base_pose: {translation: [0.0, 0.0, 0.0]}
  # The tool enters the port straight down with its tip 40 mm past it (task.start: on_port):
  # the configuration nearest [0, 0.7, 0, −1.4, 0, 1.0, 0] so, from
  # vf_drake.tasks.virtual_rcm.start_positions_on_cone (angle 0 to the entry direction).
  initial_positions:
    joint_1: 0.0
    joint_2: 0.484661022
    joint_3: 0.0
    joint_4: -1.56872494
    joint_5: 0.0
    joint_6: 1.08820669
    joint_7: 0.0
tool:
  model: package://vf_drake/tools/straight_tool.sdf
  body: tool
phantoms:
  skin:
    model: package://vf_drake/phantoms/skin_block.sdf
    pose: {translation: [0.55, 0.0, 0.25]}   # the port 0.55 m in front of the arm, 0.30 m up
task_frames:
  - {name: tool_tip, frame: tool_tip}
task: !TrocarTask
  tip_frame: tool_tip
  port_frame: port
  port: [0.0, 0.0, 0.0]
  tolerance: 1.0e-4               # 0.1 mm
  path_radius: 0.008              # the figure-eight is 16 mm wide, 8 mm across
  path_period: 5.0                # s per loop: two loops in 10 s
  depth_amplitude: 0.005
  entry_direction: [0.0, 0.0, -1.0]
  entry_depth: 0.04
  start: on_port
control_period: 0.001
# A stiff joint servo for the dynamic plant, as in virtual_rcm_serial_arm.yaml.
plant: {mode: dynamic, time_step: 0.001, pd: {revolute_kp: 2.0e5, revolute_kd: 1.0e4}}
duration: 10.0
seed: 0
trials: 1
