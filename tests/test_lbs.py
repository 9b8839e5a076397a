import numpy as np
import torch
from scipy.spatial.transform import Rotation

from zptlib import lbs, skeleton


def test_rodrigues_matches_scipy_and_is_smooth_at_zero():
    aa = torch.tensor(np.random.default_rng(0).normal(size=(50, 3)), dtype=torch.float64)
    ref = Rotation.from_rotvec(aa.numpy()).as_matrix()
    assert np.allclose(lbs.axis_angle_to_matrix(aa).numpy(), ref, atol=1e-12)
    z = torch.zeros(1, 3, dtype=torch.float64, requires_grad=True)
    lbs.axis_angle_to_matrix(z).sum().backward()
    assert torch.isfinite(z.grad).all()


def test_lbs_matches_a_slow_per_vertex_reference():
    rng = np.random.default_rng(1)
    J = skeleton.NUM_JOINTS
    joints = torch.tensor(rng.normal(size=(J, 3)), dtype=torch.float64)
    pts = torch.tensor(rng.normal(size=(30, 3)), dtype=torch.float64)
    w = rng.random((30, J))
    w = torch.tensor(w / w.sum(1, keepdims=True))
    R = lbs.axis_angle_to_matrix(torch.tensor(rng.normal(size=(2, J, 3)) * 0.5))
    G = lbs.forward_kinematics(R, joints, skeleton.PARENTS)
    A = lbs.skinning_transforms(G, joints)
    fast = lbs.blend(pts, w, A)
    for b in range(2):
        # Slow reference: walk the chain for each joint, transform every point by every joint.
        glob = []
        for j in range(J):
            T = np.eye(4)
            T[:3, :3] = R[b, j].numpy()
            p = skeleton.PARENTS[j]
            T[:3, 3] = (joints[j] - (joints[p] if p >= 0 else 0)).numpy()
            glob.append(T if p < 0 else glob[p] @ T)
        for i in range(30):
            acc = np.zeros(3)
            for j in range(J):
                M = glob[j].copy()
                M[:3, 3] -= M[:3, :3] @ joints[j].numpy()
                acc += w[i, j].item() * (M[:3, :3] @ pts[i].numpy() + M[:3, 3])
            assert np.allclose(fast[b, i].numpy(), acc, atol=1e-10)
