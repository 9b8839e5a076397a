"""The networks and the baselines: the shape module (``shape``: the occupancy auto-decoder and the
part head), the pose prior (``pose_prior``), the implicit pose deformation module (``pose_deform``)
and its joint regressor (``joints``), and the methods the paper compares with (``baselines``).
"""
