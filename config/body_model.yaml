# Upper-body model of an average 170 cm adult (paper section 3.1). SI units, radians.
# Body frame `body` sits at the hips (REP 103: x forward, y left, z up). Dimensions are for
# the left side; the right side is the mirror image (y -> -y). All scale with height / 1.70 m.
model_height_m: 1.70
# Head centre above the hips when standing: used by model scaling (standing head centre is
# hip_height_standing_m + head_center_m[2]).
hip_height_standing_m: 0.90
# Seat-to-hip-joint height of a seated person (model scaling for a seated subject).
hip_above_seat_m: 0.10
shoulder_m: [0.0, 0.18, 0.48]        # left shoulder joint centre in `body`
head_center_m: [0.0, 0.0, 0.69]      # head centre (between the ears) in `body`
upper_arm_length_m: 0.30             # shoulder joint -> elbow joint (l1)
forearm_length_m: 0.33               # elbow joint -> hand centre, the tracked end-point (l2)
upper_arm_radius_m: 0.04
forearm_radius_m: 0.035
# The upper-arm mesh starts this far from the shoulder joint, so that the arm and the torso
# it hangs from are not reported as colliding at the joint itself.
upper_arm_mesh_start_m: 0.07
# The forearm mesh stops this far short of the hand centre (about the wrist): a hand resting
# on the belly or touching the face is a natural pose, not a collision of the forearm.
forearm_mesh_end_m: 0.06
# Boxes in `body`: [x_min, x_max, y_min, y_max, z_min, z_max]
hips_box_m: [-0.10, 0.10, -0.13, 0.13, -0.10, 0.08]
torso_box_m: [-0.10, 0.09, -0.125, 0.125, 0.08, 0.55]
head_box_m: [-0.10, 0.09, -0.075, 0.075, 0.575, 0.805]
# Joint limits of the left arm in the paper's parameterisation (see mocap_ros/core/body_model.py):
# theta1 about the shoulder frame x (pitch), theta2 about y (roll), theta3 about z (yaw,
# humeral rotation), theta4 elbow flexion (0 = straight). The right arm mirrors them.
joint_limits_rad:
  theta1: [-3.30, 1.10]
  theta2: [-1.40, 3.20]
  theta3: [-2.00, 2.00]
  theta4: [0.0, 2.60]
