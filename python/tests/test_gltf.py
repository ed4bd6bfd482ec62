"""Every .glb motionspace writes (write_glb, through sample/decode/interpolate/complete and
write_motions) is valid glTF 2.0 for the Khronos validator, skins with the four largest weights
renormalised, and keys its animation at the decoded timestamps."""
import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

import motionspace as ms
from test_body import small_model

WEB = Path(__file__).resolve().parents[2] / "web"
VALIDATOR = WEB / "tools" / "validate_gltf.mjs"


def read_glb(path):
    """(json, binary chunk) of a .glb."""
    data = Path(path).read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data)
    json_length, json_type = struct.unpack_from("<I4s", data, 12)
    assert json_type == b"JSON"
    gltf = json.loads(data[20 : 20 + json_length])
    bin_length, bin_type = struct.unpack_from("<I4s", data, 20 + json_length)
    assert bin_type == b"BIN\x00"
    return gltf, data[28 + json_length : 28 + json_length + bin_length]


def accessor(gltf, binary, index):
    """An accessor's elements as a numpy array [count, components]."""
    a = gltf["accessors"][index]
    view = gltf["bufferViews"][a["bufferView"]]
    dtype = {5126: np.float32, 5123: np.uint16, 5125: np.uint32}[a["componentType"]]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[a["type"]]
    start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
    return np.frombuffer(binary, dtype=dtype, count=a["count"] * width, offset=start).reshape(a["count"], width)


def validate(files):
    if shutil.which("node") is None or not (WEB / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("node or web/node_modules (npm ci in web/) missing: skipping the Khronos validator")
    done = subprocess.run(["node", str(VALIDATOR), *map(str, files)], capture_output=True, text=True)
    reports = [json.loads(line) for line in done.stdout.splitlines()]
    assert len(reports) == len(files), done.stderr
    for r in reports:
        assert r["errors"] == 0 and r["warnings"] == 0, r
    assert done.returncode == 0


def check_motion_file(glb, npz, weights):
    """Skin influences are the top four of `weights` [V,24], renormalised; keys at the npz's anchor τ."""
    gltf, binary = read_glb(glb)
    primitive = gltf["meshes"][0]["primitives"][0]
    J = accessor(gltf, binary, primitive["attributes"]["JOINTS_0"]).astype(np.int64)
    W = accessor(gltf, binary, primitive["attributes"]["WEIGHTS_0"])
    np.testing.assert_allclose(W.sum(1), 1.0, atol=1e-6)
    top = np.sort(weights, axis=1)[:, ::-1][:, :4]
    np.testing.assert_allclose(np.sort(W, axis=1)[:, ::-1], top / top.sum(1, keepdims=True), atol=1e-5)
    used = W > 0
    assert (J[~used] == 0).all()  # an unused influence names joint 0
    for j in range(4):  # each chosen joint carries the weight the body gives it, rescaled
        rows = used[:, j]
        scale = top.sum(1)[rows]
        np.testing.assert_allclose(W[rows, j] * scale, weights[rows, J[rows, j]], atol=1e-5)
    tau = np.load(npz)["anchor_tau"]
    for sampler in gltf["animations"][0]["samplers"]:
        np.testing.assert_allclose(accessor(gltf, binary, sampler["input"])[:, 0], tau, atol=1e-6)


def test_glbs_of_a_run_are_valid(tmp_path, run_dir, anchored_path):
    space = ms.MotionSpace.load(str(run_dir))
    files = space.sample(2, seed=1, out=str(tmp_path / "sample"))["files"]
    files += space.interpolate(ms.load_dataset(anchored_path), 0, 1, steps=3, out=str(tmp_path / "interp"))["files"]
    glbs = [f for f in files if f.endswith(".glb")]
    assert len(glbs) == 5
    validate(glbs)
    model = tmp_path / "model.npz"
    subprocess.run([os.environ.get("MOTIONSPACE_CLI", "motionspace"), "body", "save", "--out", str(model)], check=True, capture_output=True)
    weights = np.load(model)["weights"]
    for glb in glbs:
        check_motion_file(glb, glb[:-4] + ".npz", weights)


def test_glbs_of_a_body_with_many_influences_are_valid(tmp_path, anchored_path):
    """A body whose vertices hang on more than four joints: the file keeps the four largest."""
    small_model(tmp_path / "small.npz", vertices=60)
    weights = np.load(tmp_path / "small.npz")["weights"]
    assert ((weights > 0).sum(1) > 4).all()
    data = ms.load_dataset(anchored_path)
    motion = {k: data[k][:2] for k in ("theta", "gamma", "tau")}
    files = ms.write_motions(str(tmp_path / "out"), motion, body=str(tmp_path / "small.npz"), betas=torch.zeros(2, 4))
    glbs = [f for f in files if f.endswith(".glb")]
    validate(glbs)
    for glb in glbs:
        check_motion_file(glb, glb[:-4] + ".npz", weights)
