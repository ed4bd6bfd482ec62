#!/usr/bin/env python3
"""Plain PyTorch versions of three motionspace workloads, for scripts/bench-vs-pytorch.sh.

What a PyTorch user would write for the same computation, at the sizes `motionspace_bench` uses:

  phase1_step            CVAE step on chi (batch 32, n = 100 anchors, 24 joints, hidden 256, dim z 64,
                         dim beta 8, the residual model's linear paths), squared errors in feature
                         units, KL, global gradient clipping, Adam.
  phase2_step            the same network; decoded 6D rotations -> matrices -> SMPL-order LBS with
                         pose correctives where model.npz has any (smplx's lbs.py) for 32 x 100 meshes with all
                         vertices, vertex MSE against the target meshes, Adam.
  body_forward_backward  LBS of 100 frames (per-frame betas, rotations, translation) and backward of
                         sum(v^2) to all inputs.

Prints one line per workload: `NAME MS` (median milliseconds per iteration after warm-up).
"""
import argparse
import statistics
import time

import numpy as np
import torch

N, J, H, Z, NB_DECODER, BATCH = 100, 24, 256, 64, 8, 32
D = N * J * 6 + N * 3 + N


def load_body(path):
    f = np.load(path)
    v_template = torch.tensor(f["v_template"], dtype=torch.float32)
    V = v_template.shape[0]
    body = {
        "v_template": v_template,
        "shapedirs": torch.tensor(f["shapedirs"], dtype=torch.float32),
        "posedirs": torch.tensor(f["posedirs"], dtype=torch.float32).reshape(V * 3, -1).t().contiguous(),
        "J_regressor": torch.tensor(np.asarray(f["J_regressor"]), dtype=torch.float32),
        "weights": torch.tensor(f["weights"], dtype=torch.float32),
        "parents": [int(p) for p in f["kintree_table"][0]],
    }
    body["parents"][0] = -1
    if not body["posedirs"].any():  # a body without pose correctives (motionspace skips them too)
        body["posedirs"] = None
    return body


def rot6d_to_matrix(d6):
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = torch.nn.functional.normalize(a1, dim=-1)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack((b1, b2, b3), dim=-2)


def lbs(body, betas, R, trans):
    """smplx's lbs: betas [B,NB], R [B,J,3,3], trans [B,3] -> vertices [B,V,3]."""
    B = betas.shape[0]
    v_shaped = body["v_template"] + torch.einsum("bl,mkl->bmk", betas, body["shapedirs"])
    Jr = torch.einsum("bik,ji->bjk", v_shaped, body["J_regressor"])
    ident = torch.eye(3)
    pose_feature = (R[:, 1:] - ident).reshape(B, -1)
    v_posed = v_shaped
    if body["posedirs"] is not None:
        v_posed = v_posed + torch.matmul(pose_feature, body["posedirs"]).view(B, -1, 3)
    parents = body["parents"]
    rel = Jr.clone()
    rel[:, 1:] = Jr[:, 1:] - Jr[:, parents[1:]]
    T = torch.cat([torch.cat([R, rel.unsqueeze(-1)], -1),
                   torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(B, J, 1, 4)], -2)
    chain = [T[:, 0]]
    for j in range(1, J):
        chain.append(torch.matmul(chain[parents[j]], T[:, j]))
    G = torch.stack(chain, 1)
    GJ = torch.matmul(G[:, :, :3, :3], Jr.unsqueeze(-1))
    A = G - torch.nn.functional.pad(GJ, [3, 0, 0, 1])
    Tv = torch.einsum("vj,bjrc->bvrc", body["weights"], A)
    vh = torch.cat([v_posed, torch.ones(B, v_posed.shape[1], 1)], -1)
    return torch.matmul(Tv, vh.unsqueeze(-1))[..., :3, 0] + trans.unsqueeze(1)


class Cvae(torch.nn.Module):
    """The MLP CVAE with the residual model's linear paths (encoder projection frozen)."""

    def __init__(self):
        super().__init__()
        self.encoder = torch.nn.Sequential(torch.nn.Linear(D, H), torch.nn.ELU(), torch.nn.Linear(H, H), torch.nn.ELU())
        self.mu, self.logvar = torch.nn.Linear(H, Z), torch.nn.Linear(H, Z)
        self.enc_linear = torch.nn.Linear(D, Z).requires_grad_(False)
        self.decoder = torch.nn.Sequential(torch.nn.Linear(Z + NB_DECODER, H), torch.nn.ELU(), torch.nn.Linear(H, H), torch.nn.ELU())
        self.head = torch.nn.Linear(H, N * J * 6 + N * 3 + 1 + (N - 1))
        self.dec_linear = torch.nn.Linear(Z, N * J * 6 + N * 3)
        self.dec_duration = torch.nn.Linear(Z, 1)
        self.dec_beta = torch.nn.Linear(NB_DECODER, N * J * 6 + N * 3 + 1)

    def forward(self, x, betas):
        h = self.encoder(x)
        mu, logvar = self.mu(h) + self.enc_linear(x), self.logvar(h)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        out = self.head(self.decoder(torch.cat([z, betas], 1)))
        R = N * J * 6 + N * 3
        lin = torch.cat([self.dec_linear(z), self.dec_duration(z)], 1) + self.dec_beta(betas)
        out = torch.cat([out[:, :R + 1] + lin, out[:, R + 1:]], 1)
        theta, gamma = out[:, :N * J * 6].view(-1, N, J, 6), out[:, N * J * 6:R].view(-1, N, 3)
        duration = 0.5 + torch.sigmoid(out[:, R:R + 1])
        tau = duration * torch.cat([torch.zeros_like(duration), torch.cumsum(torch.softmax(out[:, R + 1:], -1), -1)], -1)
        kl = (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(1)).mean()
        return theta, gamma, tau, kl


def chi(batch):
    theta = torch.randn(batch, N, J, 6)
    return theta, torch.randn(batch, N, 3), torch.cumsum(torch.rand(batch, N), 1), torch.randn(batch, NB_DECODER)


def timed(step, iterations, warmup=2):
    for _ in range(warmup):
        step()
    times = []
    for _ in range(iterations):
        t0 = time.perf_counter()
        step()
        times.append(1000 * (time.perf_counter() - t0))
    return statistics.median(times)


def make_step(phase, body):
    torch.manual_seed(0)
    model = Cvae()
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    theta, gamma, tau, betas = chi(BATCH)
    x = torch.cat([theta.flatten(1), gamma.flatten(1), tau], 1)
    target = None
    nb = body["shapedirs"].shape[2]
    frame_betas = torch.nn.functional.pad(betas, [0, nb - NB_DECODER]).repeat_interleave(N, 0)  # [B*N,NB]
    if phase == 2:
        with torch.no_grad():
            target = lbs(body, frame_betas, rot6d_to_matrix(theta.reshape(-1, J, 6)), gamma.reshape(-1, 3))

    def step():
        th, ga, ta, kl = model(x, betas)
        lt = (ta - tau).pow(2).sum(1).mean()
        if phase == 1:
            loss = (th - theta).pow(2).flatten(1).sum(1).mean() + (ga - gamma).pow(2).flatten(1).sum(1).mean() + lt
        else:
            verts = lbs(body, frame_betas, rot6d_to_matrix(th.reshape(-1, J, 6)), ga.reshape(-1, 3))
            loss = (verts - target).pow(2).sum() / BATCH + lt
        loss = loss + 0.01 * kl
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        opt.step()

    return step


def body_forward_backward(body):
    torch.manual_seed(0)
    frames = 100
    betas = torch.randn(frames, body["shapedirs"].shape[2], requires_grad=True)
    aa = 0.3 * torch.randn(frames, J, 3)
    angle = aa.norm(dim=-1, keepdim=True)
    k = aa / angle
    Kx = torch.zeros(frames, J, 3, 3)
    Kx[..., 0, 1], Kx[..., 0, 2], Kx[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    Kx = Kx - Kx.transpose(-1, -2)
    s, c = torch.sin(angle).unsqueeze(-1), torch.cos(angle).unsqueeze(-1)
    R = (torch.eye(3) + s * Kx + (1 - c) * Kx @ Kx).requires_grad_(True)
    trans = torch.randn(frames, 3, requires_grad=True)

    def step():
        lbs(body, betas, R, trans).square().sum().backward()

    return step


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--body", required=True, help="model.npz (motionspace body save --body procedural --out model.npz)")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch's default)")
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("workloads", nargs="*", default=["phase1_step", "phase2_step", "body_forward_backward"])
    a = p.parse_args()
    if a.threads > 0:
        torch.set_num_threads(a.threads)
    body = load_body(a.body)
    for w in a.workloads:
        if w == "phase1_step":
            ms = timed(make_step(1, body), max(a.iterations, 10))
        elif w == "phase2_step":
            ms = timed(make_step(2, body), a.iterations)
        elif w == "body_forward_backward":
            ms = timed(body_forward_backward(body), max(a.iterations, 10))
        else:
            raise SystemExit(f"unknown workload {w}")
        print(f"{w} {ms:.2f}", flush=True)


if __name__ == "__main__":
    main()
