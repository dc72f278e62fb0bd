# The leg chain standing on its foot, re-rooted at the sole: balance it upright
# (robots/leg_balance.py; schema LegBalanceConfig). State x = (q, v) of ankle, knee, hip pitch.
defaults:
  - leg_balance_schema

name: leg_balance
source_robot: talos                  # example-robot-data robot (erd.load name) the leg is cut from
joints: [leg_left_3_joint, leg_left_4_joint, leg_left_5_joint]  # stance leg chain, hip outward
labels: [hip_pitch, knee, ankle_pitch]  # short names, same order as joints; null: joint names
reference_posture: half_sitting      # SRDF posture of every other joint and of "upright"
posture: {}                          # per-joint angles (rad) replacing that posture, by joint name
sole_frame: null                     # source frame on the sole = the ground; null: foot's *sole* frame
ankle_height: null                   # m; set instead of a sole frame (source's world axes)
support: [-0.1, 0.1]                 # [heel, toe] (m) along x from the ankle; the ZMP must stay in
tilt_bound: 0.3                      # top-body tilt from upright (rad) that fails; reward's scale
com_bound: 0.1                       # |CoM x| from above the ankle (m) that fails; reward's scale
limit_margin: 0.0                    # q within this (rad) of a source position limit fails
reinit_offset: [0.011, 0.0, 0.0, 0.001, 0.0, 0.0]  # (dq, dv) from upright, ankle/knee/hip order
reward_com_weight: 0.5               # w of r = (1 - w) r_tilt + w r_com
effort_limit: null                   # null: the URDF's (Talos 160/300/160 N·m)
