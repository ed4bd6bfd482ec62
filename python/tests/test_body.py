"""BodyModel from Python: shapes, attributes, smplx-order LBS equality, gradients."""
import numpy as np
import pytest
import torch

import motionspace as ms
from conftest import run_cli

# SMPL's kinematic tree.
SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]


def rodrigues(axis_angle):
    """[B,3] → [B,3,3], as smplx's batch_rodrigues."""
    angle = torch.norm(axis_angle + 1e-8, dim=1, keepdim=True)
    axis = axis_angle / angle
    cos, sin = torch.cos(angle)[:, :, None], torch.sin(angle)[:, :, None]
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    zeros = torch.zeros_like(x)
    K = torch.stack([zeros, -z, y, z, zeros, -x, -y, x, zeros], dim=1).view(-1, 3, 3)
    eye = torch.eye(3, dtype=axis_angle.dtype)[None]
    return eye + sin * K + (1 - cos) * torch.bmm(K, K)


def plain_lbs(model, betas, poses, trans):
    """smplx's lbs(): shape blend shapes, joints, pose correctives, rigid transforms, skinning."""
    v_template = torch.as_tensor(model["v_template"], dtype=torch.float64)
    shapedirs = torch.as_tensor(model["shapedirs"], dtype=torch.float64)[:, :, : betas.shape[1]]
    J_regressor = torch.as_tensor(model["J_regressor"], dtype=torch.float64)
    W = torch.as_tensor(model["weights"], dtype=torch.float64)
    parents = torch.as_tensor(model["kintree_table"][0], dtype=torch.long)
    B, J = betas.shape[0], J_regressor.shape[0]
    v_shaped = v_template + torch.einsum("bl,mkl->bmk", betas, shapedirs)
    Jt = torch.einsum("bik,ji->bjk", v_shaped, J_regressor)
    R = rodrigues(poses.reshape(-1, 3)).view(B, J, 3, 3)
    v_posed = v_shaped
    if "posedirs" in model:
        posedirs = torch.as_tensor(model["posedirs"], dtype=torch.float64).reshape(-1, (J - 1) * 9).T
        pose_feature = (R[:, 1:] - torch.eye(3, dtype=torch.float64)).reshape(B, -1)
        v_posed = v_shaped + torch.matmul(pose_feature, posedirs).view(B, -1, 3)
    rel = Jt.clone()
    rel[:, 1:] -= Jt[:, parents[1:]]
    T = torch.zeros(B, J, 4, 4, dtype=torch.float64)
    T[:, :, :3, :3] = R
    T[:, :, :3, 3] = rel
    T[:, :, 3, 3] = 1
    chain = [T[:, 0]]
    for j in range(1, J):
        chain.append(torch.matmul(chain[parents[j]], T[:, j]))
    A = torch.stack(chain, dim=1)
    posed_joints = A[:, :, :3, 3].clone()
    A_rel = A.clone()
    A_rel[:, :, :3, 3] -= torch.einsum("bjik,bjk->bji", A[:, :, :3, :3], Jt)
    Tv = torch.einsum("vj,bjik->bvik", W, A_rel)
    v_h = torch.cat([v_posed, torch.ones_like(v_posed[..., :1])], dim=2)
    verts = torch.einsum("bvik,bvk->bvi", Tv, v_h)[..., :3]
    return verts + trans[:, None], posed_joints + trans[:, None]


def small_model(path, vertices=40, num_betas=4, seed=0):
    """A random SMPL-layout model.npz small enough for gradcheck."""
    rng = np.random.default_rng(seed)
    J = 24
    weights = rng.random((vertices, J)) ** 4
    weights /= weights.sum(1, keepdims=True)
    J_regressor = rng.random((J, vertices)) ** 4
    J_regressor /= J_regressor.sum(1, keepdims=True)
    np.savez(path, v_template=rng.normal(size=(vertices, 3)) * 0.3, shapedirs=rng.normal(size=(vertices, 3, num_betas)) * 0.01,
             posedirs=rng.normal(size=(vertices, 3, (J - 1) * 9)) * 0.01, J_regressor=J_regressor, weights=weights,
             kintree_table=np.stack([np.array([4294967295] + SMPL_PARENTS[1:], dtype=np.int64), np.arange(J)]),
             f=rng.integers(0, vertices, size=(20, 3)))


def test_attributes_and_shapes():
    body = ms.BodyModel.load("procedural")
    assert body.num_vertices == 6140 and body.num_joints == 24
    assert body.parents == SMPL_PARENTS
    assert body.faces.dtype == torch.int64 and body.faces.shape[1] == 3
    B = 3
    v, j = body.forward(torch.zeros(B, body.num_betas), torch.zeros(B, 72), torch.tensor([[0.0, 1.0, 0.0]] * B))
    assert v.shape == (B, 6140, 3) and j.shape == (B, 24, 3)
    assert torch.allclose(v.mean(1)[:, 1] - 1.0, v.mean(1)[0, 1] - 1.0)  # translation applied per body


def test_forward_equals_plain_pytorch_lbs(tmp_path):
    """The same model.npz through motionspace and through smplx's order of operations."""
    run_cli("body", "save", "--out", tmp_path / "model.npz")
    model = dict(np.load(tmp_path / "model.npz"))
    body = ms.BodyModel.load(f"smpl:{tmp_path / 'model.npz'}")
    torch.manual_seed(0)
    betas = torch.randn(4, body.num_betas)
    poses = torch.randn(4, 72) * 0.4
    trans = torch.randn(4, 3)
    v, j = body(betas, poses, trans)
    v_ref, j_ref = plain_lbs(model, betas.double(), poses.double(), trans.double())
    assert (v.double() - v_ref).abs().max().item() < 1e-5
    assert (j.double() - j_ref).abs().max().item() < 1e-5


def test_forward_with_pose_correctives_equals_plain_lbs(tmp_path):
    small_model(tmp_path / "small.npz")
    model = dict(np.load(tmp_path / "small.npz"))
    body = ms.BodyModel.load(str(tmp_path / "small.npz"))
    torch.manual_seed(1)
    betas, poses, trans = torch.randn(2, 4), torch.randn(2, 72) * 0.5, torch.randn(2, 3)
    v, j = body(betas, poses, trans)
    v_ref, j_ref = plain_lbs(model, betas.double(), poses.double(), trans.double())
    assert (v.double() - v_ref).abs().max().item() < 1e-5
    assert (j.double() - j_ref).abs().max().item() < 1e-5


def test_gradients_through_forward_pass_gradcheck(tmp_path):
    small_model(tmp_path / "small.npz", vertices=12)
    body = ms.BodyModel.load(str(tmp_path / "small.npz")).to(dtype=torch.float64)
    assert body.faces.dtype == torch.int64
    torch.manual_seed(2)
    betas = torch.randn(2, 4, dtype=torch.float64, requires_grad=True)
    poses = (torch.randn(2, 72, dtype=torch.float64) * 0.5).requires_grad_()
    trans = torch.randn(2, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda b, p, t: body.forward(b, p, t), (betas, poses, trans), eps=1e-6, atol=1e-5)


def test_autograd_from_python_fits_a_pose():
    """A few Adam steps on the pose through the body reduce a vertex loss: gradients reach Python."""
    body = ms.BodyModel.load("procedural")
    target, _ = body(torch.zeros(1, body.num_betas), torch.full((1, 72), 0.2), torch.zeros(1, 3))
    poses = torch.zeros(1, 72, requires_grad=True)
    optimiser = torch.optim.Adam([poses], lr=0.05)
    losses = []
    for _ in range(20):
        v, _ = body(torch.zeros(1, body.num_betas), poses, torch.zeros(1, 3))
        loss = (v - target).pow(2).sum()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    assert losses[-1] < 0.2 * losses[0]


def test_errors_are_python_exceptions(tmp_path):
    with pytest.raises(OSError, match="nowhere.npz"):
        ms.BodyModel.load(str(tmp_path / "nowhere.npz"))
    with pytest.raises(ValueError, match="unknown|expected"):
        ms.BodyModel.load("no-such-body")
    body = ms.BodyModel.load("procedural")
    with pytest.raises(ValueError, match=r"poses: expected \[B,3J\]"):
        body(torch.zeros(1, 2), torch.zeros(1, 70), torch.zeros(1, 3))
    with pytest.raises(ValueError, match=r"poses: expected \[B,72\]"):
        body(torch.zeros(1, 2), torch.zeros(1, 69), torch.zeros(1, 3))
    with pytest.raises(ValueError, match="trans"):
        body(torch.zeros(1, 2), torch.zeros(1, 72), torch.zeros(2, 3))
