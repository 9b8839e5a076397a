"""Training the modules: the shape module (``train_shape``), its part head (``train_parts``), the pose
prior (``train_pose_prior``), the pose deformation module (``train_pose``) and its kinematic variant
(``train_joints``), and data-parallel training (``distributed``).
"""
