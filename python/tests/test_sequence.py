"""Long motions as sequences of latent cycles from Python: encode_sequence, decode_sequence and
generate give what encode-sequence, decode-sequence and generate write."""
import numpy as np
import pytest
import torch

import motionspace as ms
from conftest import run_cli


@pytest.fixture(scope="module")
def long_walk(tmp_path_factory):
    """One synthetic recording of five walking cycles, written by the CLI."""
    path = tmp_path_factory.mktemp("long") / "long.npz"
    run_cli("synth", "--count", 1, "--seed", 9, "--cycles", 5, "--actions", "walk", "--out", path)
    return path


def test_encode_decode_sequence_matches_the_cli(tmp_path, run_dir, long_walk):
    space = ms.MotionSpace.load(str(run_dir))
    seq = space.encode_sequence(str(long_walk))
    raw = ms.load_dataset(long_walk)
    frames = int(raw["offsets"][1])
    assert int(seq["boundaries"][0]) == 0 and int(seq["boundaries"][-1]) == frames - 1
    assert seq["z"].shape[1] == space.latent_dim and len(seq["labels"]) == seq["z"].shape[0]
    run_cli("encode-sequence", "--model", run_dir, "--data", long_walk, "--out", tmp_path / "seq.npz")
    cli = np.load(tmp_path / "seq.npz")
    np.testing.assert_array_equal(cli["boundaries"], seq["boundaries"].numpy())
    np.testing.assert_allclose(cli["z"], seq["z"].numpy(), atol=1e-4)
    motion = space.decode_sequence(seq, out=str(tmp_path / "py"))
    assert motion["poses"].shape == (frames, 24, 3) and motion["trans"].shape == (frames, 3)
    run_cli("decode-sequence", "--model", run_dir, "--seq", tmp_path / "seq.npz", "--out", tmp_path / "cli")
    np.testing.assert_allclose(np.load(tmp_path / "cli/sequence.npz")["trans"], np.load(tmp_path / "py/sequence.npz")["trans"], atol=1e-4)
    # The cut's templates, chosen by name, reach the library the same way from both.
    right = space.encode_sequence(str(long_walk), cut="right")
    run_cli("encode-sequence", "--model", run_dir, "--data", long_walk, "--cut", "right", "--out", tmp_path / "right.npz")
    np.testing.assert_array_equal(np.load(tmp_path / "right.npz")["boundaries"], right["boundaries"].numpy())
    with pytest.raises(ValueError, match="cut"):
        space.encode_sequence(str(long_walk), cut="middle")
    # Without the space's own templates the built-in walks cut it, as --space-templates 0.
    walks = space.encode_sequence(str(long_walk), space_templates=0)
    assert str(walks["cut"]) in ("left", "right", "both")
    run_cli("encode-sequence", "--model", run_dir, "--data", long_walk, "--space-templates", 0, "--out", tmp_path / "walks.npz")
    np.testing.assert_array_equal(np.load(tmp_path / "walks.npz")["boundaries"], walks["boundaries"].numpy())
    assert str(seq["cut"]) in ("left", "right", "both", "space")
    error = space.sequence_error(str(long_walk), seq, motion)
    assert 0 < error["whole_mm"] < 1.2 * error["per_cycle_mm"] + 5.0
    continuity = space.sequence_continuity(motion, seq["boundaries"])
    hard = space.sequence_continuity(space.decode_sequence(seq, blend=0.0), seq["boundaries"])
    assert continuity["boundaries"] == len(seq["boundaries"]) - 2
    assert continuity["velocity_jump_boundary"] < hard["velocity_jump_boundary"]
    # Planted frame by frame, as --plant-feet: only the legs' joints and the root translation move,
    # and the recorded path is kept (within a few centimetres; on the walks' cut, whose cycles this
    # seconds-trained run decodes least badly).
    motion = space.decode_sequence(walks)
    planted = space.decode_sequence(walks, plant_feet=True)
    legs = [1, 2, 4, 5, 7, 8]
    others = [j for j in range(24) if j not in legs]
    torch.testing.assert_close(planted["poses"][:, others], motion["poses"][:, others])
    assert not torch.equal(planted["poses"][:, legs], motion["poses"][:, legs])
    assert float((planted["trans"] - motion["trans"]).abs().max()) < 0.1
    run_cli("decode-sequence", "--model", run_dir, "--seq", tmp_path / "walks.npz", "--plant-feet", "--out", tmp_path / "cli_planted")
    np.testing.assert_allclose(np.load(tmp_path / "cli_planted/sequence.npz")["trans"], planted["trans"].numpy(), atol=1e-4)


def test_generate_from_a_plan(tmp_path, run_dir):
    space = ms.MotionSpace.load(str(run_dir))
    out = space.generate("walk:2,run:1", transition_cycles=1, out=str(tmp_path / "gen"))
    seq, motion = out["sequence"], out["motion"]
    assert list(seq["labels"]) == ["walk", "walk", "walk>run", "run"]
    assert str(seq["placement"]) == "chained"
    assert motion["poses"].shape[0] == int(seq["boundaries"][-1]) + 1
    assert (tmp_path / "gen/motion.glb").exists() and (tmp_path / "gen/sequence.npz").exists()
    # The same sequence decodes to the same motion.
    again = space.decode_sequence(str(tmp_path / "gen/sequence.npz"))
    torch.testing.assert_close(again["trans"], motion["trans"])
    # Its feet are planted where the blend works unless asked not to (as --no-plant-boundaries).
    blended = space.decode_sequence(str(tmp_path / "gen/sequence.npz"), plant_boundaries=False)
    assert blended["poses"].shape == motion["poses"].shape and not torch.equal(blended["poses"], motion["poses"])


def test_bad_plans_raise_with_the_field(run_dir):
    space = ms.MotionSpace.load(str(run_dir))
    with pytest.raises(Exception, match="known: .*walk"):
        space.generate("fly:2")
    with pytest.raises(Exception, match="positive"):
        space.generate("walk:0")


def test_complete_sequence_from_markers(tmp_path, run_dir, long_walk):
    """Noisy markers of a recording (those `eval sequence-completion` simulates and writes) completed as one latent sequence."""
    run_cli("eval", "sequence-completion", "--model", run_dir, "--data", long_walk, "--seconds", 4, "--iterations", 10,
            "--frame-iterations", 40, "--cycle-iterations", 10, "--candidates", 0, "--out", tmp_path / "ev")
    marker_file = next((tmp_path / "ev/completed").glob("*_markers.npz"))
    markers = np.load(marker_file)
    times = [float(t) for t in np.load(str(marker_file).replace("_markers", "_times"))["times"]]
    space = ms.MotionSpace.load(str(run_dir))
    observed = dict(markers=torch.from_numpy(markers["markers"]).float(), marker_vertices=torch.from_numpy(markers["vids"]).long())
    out = space.complete_sequence(**observed, times=times, candidates=0, iterations=20, out=str(tmp_path / "py"))
    assert out["motion"]["poses"].shape == (len(times), 24, 3)
    assert len(out["residual_mm"]) == len(times)
    assert out["data_loss"][1] < out["data_loss"][0]
    assert int(out["sequence"]["boundaries"][-1]) == len(times) - 1
    assert (tmp_path / "py/motion.glb").exists() and (tmp_path / "py/sequence.npz").exists()
    uneven = list(times)
    uneven[3] += 0.01
    with pytest.raises(Exception, match="evenly spaced"):
        space.complete_sequence(**observed, times=uneven, candidates=0, iterations=1)
