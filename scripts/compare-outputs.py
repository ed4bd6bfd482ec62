#!/usr/bin/env python3
"""Compares two output folders of the command line (e.g. `motionspace demo` by two builds):
metrics.json and every other JSON key by key, timings and the folders' own paths apart; npz array by array (their zip
entries carry the time they were written); checkpoints entry by entry, their metadata without
timings; every other file byte for byte.
Usage: scripts/compare-outputs.py BEFORE_DIR AFTER_DIR (exit 1 when anything differs)."""
import filecmp, json, pathlib, re, sys

before, after = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
# The keys that hold how long something took (metrics' "seconds", the training summary's step and
# GradNorm milliseconds, the checkpoints' summed step times), and nothing else.
timing = re.compile(r"^(seconds|epoch_seconds|(step|gradnorm|communication)_(ms_phase\d|time))$")
written = re.compile(r"written \d{4}-\d\d-\d\d \d\d:\d\d UTC|<h2>Time</h2>.*?</table>", re.S)  # when, and how long

def strip(value, root):
    """The JSON without timings, which no two runs share, and with `root` (the folder the outputs
    were written to) out of the paths it names."""
    if isinstance(value, dict):
        return {k: strip(v, root) for k, v in value.items() if not timing.search(k)}
    if isinstance(value, list):
        return [strip(v, root) for v in value]
    if isinstance(value, str):
        return value.replace(str(root), "OUT")
    return value

def same_npz(a, b):
    import numpy as np
    with np.load(a, allow_pickle=False) as x, np.load(b, allow_pickle=False) as y:
        return sorted(x.files) == sorted(y.files) and all(np.array_equal(x[k], y[k]) for k in x.files)

def same_checkpoint(a, b):
    """LibTorch archives (zip): the same tensors (as a multiset of their bytes: the archive numbers
    its storages in an order that changes between runs, and data.pkl and code/ name them by those numbers) and the JSON metadata
    (motionspace.checkpoint.v1) equal without the timings it records."""
    import collections, hashlib, zipfile

    def contents(path, root):
        storages, metadata = collections.Counter(), []
        with zipfile.ZipFile(path) as z:
            for name in z.namelist():
                if name.endswith("data.pkl") or "/code/" in name:  # the storages' names and layout, which are renumbered
                    continue
                data = z.read(name)
                try:
                    parsed = json.loads(data)
                except ValueError:
                    parsed = None
                if isinstance(parsed, dict):
                    metadata.append(strip(parsed, root))
                else:
                    storages[hashlib.sha256(data).hexdigest()] += 1
        return storages, metadata

    (x, mx), (y, my) = contents(a, before), contents(b, after)
    return x == y and mx == my

def same(a, b):
    if a.suffix == ".json":
        return strip(json.loads(a.read_text()), before) == strip(json.loads(b.read_text()), after)
    if a.suffix == ".jsonl":
        lines = lambda path, root: [strip(json.loads(line), root) for line in path.read_text().splitlines() if line.strip()]
        return lines(a, before) == lines(b, after)
    if a.suffix == ".pt":
        return same_checkpoint(a, b)
    if a.suffix == ".npz":
        return same_npz(a, b)
    if a.suffix in (".html", ".txt", ".csv"):  # pages name the files they show and when they were written
        def page(path, root):
            return written.sub("written", path.read_text().replace(str(root), "OUT"))
        return page(a, before) == page(b, after)
    return filecmp.cmp(a, b, shallow=False)

differences = 0
files = sorted(p.relative_to(before) for p in before.rglob("*") if p.is_file() and p.suffix != ".log")
for rel in files:
    a, b = before / rel, after / rel
    if not b.exists():
        print(f"missing after: {rel}"); differences += 1; continue
    if not same(a, b):
        print(f"differs: {rel}"); differences += 1
extra = sorted(p.relative_to(after) for p in after.rglob("*") if p.is_file() and p.suffix != ".log"
               and not (before / p.relative_to(after)).exists())
for rel in extra:
    print(f"new after: {rel}"); differences += 1
print(f"{len(files)} files compared, {differences} differ")
sys.exit(1 if differences else 0)
