# A humanoid leg hanging from its fixed pelvis reaches and holds a target posture
# (robots/leg_swing.py; schema LegSwingConfig). State x = (q, v) of hip pitch, knee, ankle pitch.
defaults:
  - leg_swing_schema

name: leg_swing
source_robot: talos                  # example-robot-data robot (erd.load name) the leg is cut from
joints: [leg_left_3_joint, leg_left_4_joint, leg_left_5_joint]  # kept joints, hip outward
labels: [hip_pitch, knee, ankle_pitch]  # short names: q_<label>, v_<label>, u_<label>; null: joints
reference_posture: half_sitting      # SRDF posture fixing every other joint; null: neutral q
posture: {}                          # per-joint angles (rad) replacing that posture, by joint name
target: [-0.4, 0.8, -0.4]            # q* (rad) to reach and hold, in the order of joints
initial_state: [0.0, 0.05, 0.0, 0.0, 0.0, 0.0]  # (q, v) at the start: hanging, knee off its 0 limit
reinit_state: null                   # (q, v) after a failure; null: initial_state
reward_width: 0.5                    # s_q (rad) of r = exp(-|q - q*|^2/(2 s_q^2) - |v|^2/(2 s_v^2))
reward_velocity_width: 2.0           # s_v (rad/s); null: no velocity term
limit_margin: 0.0                    # q within this (rad) of a URDF position limit fails
hold_tolerance: 0.0872664626         # held: max |q - q*| averaged over the last 5 s <= this (5 deg)
effort_limit: null                   # null: the URDF's (Talos 160/300/160 N·m)
