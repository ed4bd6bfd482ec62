"""What motionspace writes opens where animators work: Debian's Blender, run headless, imports a
sampled motion's .glb and .bvh with its own importers (scripts/blender/inspect_motion.py): one
armature of 24 bones named as SMPL's, the skinned mesh with the body's vertex count (glb), an
action whose frame range spans the motion's duration at the scene's rate, and every joint within
1 cm of ours at chosen times. Skipped only when Blender is absent."""
import json
import shutil
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest
import torch

import motionspace as ms

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "blender" / "inspect_motion.py"
SMPL_NAMES = ms.BodyModel.load("procedural").joint_names


def blender_inspect(path, out, times):
    """Blender's report of one file (see inspect_motion.py)."""
    if shutil.which("blender") is None:
        pytest.skip("blender not found (Debian's blender: scripts/install-deps.sh installs it for the tests)")
    done = subprocess.run(["blender", "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(SCRIPT), "--",
                           str(path), str(out), "--times", ",".join(f"{t:.9f}" for t in times)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return json.loads(Path(out).read_text())


def joints_of(poses, trans, betas):
    """Our joints [T,24,3] of AMASS-style rows (poses [T,72], trans [T,3]) on the procedural body."""
    body = ms.BodyModel.load("procedural")
    T = poses.shape[0]
    b = torch.as_tensor(betas, dtype=torch.float32)[: body.num_betas].expand(T, -1)
    _, joints = body.forward(b, torch.as_tensor(poses, dtype=torch.float32), torch.as_tensor(trans, dtype=torch.float32))
    return joints.numpy()


def blender_joints(report, index):
    """Blender's joints at the report's time `index`, in SMPL order [24,3]."""
    return np.array([report["joints"][name][index] for name in SMPL_NAMES])


@pytest.fixture(scope="module")
def written(run_dir, tmp_path_factory):
    """One sampled motion as npz, glb and bvh (metres)."""
    out = tmp_path_factory.mktemp("blender")
    space = ms.MotionSpace.load(str(run_dir))
    motion = space.sample(1, seed=4)
    files = space.write(str(out), motion, prefix="sample", bvh=True)
    assert [Path(f).suffix for f in files] == [".npz", ".glb", ".bvh"]
    return out, dict(np.load(out / "sample_000.npz"))


def test_blender_imports_the_glb_with_skeleton_skin_and_timing(written, tmp_path):
    out, npz = written
    tau = npz["anchor_tau"]
    picks = [0, len(tau) // 3, len(tau) - 1]
    report = blender_inspect(out / "sample_000.glb", tmp_path / "glb.json", [float(tau[k]) for k in picks])
    assert len(report["armatures"]) == 1
    assert sorted(report["armatures"][0]["bones"]) == sorted(SMPL_NAMES)
    assert report["mesh_vertices"] == [ms.BodyModel.load("procedural").num_vertices]
    assert report["mesh_skinned_to"] == [[report["armatures"][0]["name"]]]
    assert len(report["actions"]) == 1
    first, last = report["actions"][0]["frame_range"]
    assert (last - first) / report["fps"] == pytest.approx(float(tau[-1]), abs=1.0 / report["fps"])
    ours = joints_of(npz["anchor_poses"][picks], npz["anchor_trans"][picks], npz["betas"])
    for i in range(len(picks)):
        assert np.abs(blender_joints(report, i) - ours[i]).max() < 0.01, f"anchor {picks[i]}"


def test_blender_imports_the_bvh_with_skeleton_and_timing(written, tmp_path):
    out, npz = written
    fps = float(npz["mocap_framerate"])
    T = npz["poses"].shape[0]
    picks = [0, T // 2, T - 1]
    report = blender_inspect(out / "sample_000.bvh", tmp_path / "bvh.json", [k / fps for k in picks])
    assert len(report["armatures"]) == 1
    assert sorted(report["armatures"][0]["bones"]) == sorted(SMPL_NAMES)
    assert report["fps"] == pytest.approx(fps)
    first, last = report["actions"][0]["frame_range"]
    assert last - first == T - 1
    ours = joints_of(npz["poses"][picks], npz["trans"][picks], npz["betas"])
    for i in range(len(picks)):
        assert np.abs(blender_joints(report, i) - ours[i]).max() < 0.01, f"frame {picks[i]}"


def test_render_script_draws_the_body_with_blenders_renderer(written, tmp_path):
    # scripts/render-blender.sh, as the README shows it: one frame of the glb rendered headless.
    if shutil.which("blender") is None:
        pytest.skip("blender not found (Debian's blender: scripts/install-deps.sh installs it for the tests)")
    out, _ = written
    png = tmp_path / "frame.png"
    script = Path(__file__).resolve().parents[2] / "scripts" / "render-blender.sh"
    done = subprocess.run(["bash", str(script), str(out / "sample_000.glb"), str(png), "--time", "0.3", "--size", "160x120", "--samples", "4"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert f"wrote {png}" in done.stdout
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == (160, 120)
    # Not a blank frame: the decompressed scanlines hold many distinct values (body, floor, sky).
    chunks, at = [], 8
    while at < len(data):
        length, kind = int.from_bytes(data[at:at + 4], "big"), data[at + 4:at + 8]
        if kind == b"IDAT":
            chunks.append(data[at + 8:at + 8 + length])
        at += 12 + length
    assert len(set(zlib.decompress(b"".join(chunks)))) > 30
