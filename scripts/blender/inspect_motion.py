"""What Blender makes of a motion file motionspace wrote: run headless as

    blender -b --factory-startup --python scripts/blender/inspect_motion.py -- FILE.glb|FILE.bvh OUT.json [--times T1,T2,...]

Imports the file into an empty scene with Blender's own importers (glTF 2.0, BVH) and writes
OUT.json: the armatures and their bone names, the meshes' vertex counts, the action's frame range
and the scene's frame rate, and at each time T (seconds from the motion's first frame) the world
position of every bone's head, turned back from Blender's Z up to motionspace's Y up
((x, y, z) -> (x, z, -y), the inverse of both importers' default axis change).
"""
import json
import sys

import numpy

# Debian's Blender 3.4 glTF importer still calls numpy.bool, which numpy 1.24 removed.
if "bool" not in numpy.__dict__:
    numpy.bool = bool

import builtins  # noqa: E402

import bpy  # noqa: E402
from io_anim_bvh import import_bvh  # noqa: E402


def open_without_universal_newlines(file, mode="r", *args, **kwargs):
    return builtins.open(file, mode.replace("U", ""), *args, **kwargs)


# Its BVH importer opens files with mode 'rU', which Python 3.11 refuses (ValueError).
import_bvh.open = open_without_universal_newlines


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    if len(argv) < 2:
        raise SystemExit("usage: blender -b --python inspect_motion.py -- FILE.glb|FILE.bvh OUT.json [--times T1,T2,...]")
    times = []
    if "--times" in argv:
        times = [float(t) for t in argv[argv.index("--times") + 1].split(",")]
    return argv[0], argv[1], times


def import_motion(path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if path.endswith(".bvh"):
        # One Blender frame per BVH frame, the scene at the file's rate.
        bpy.ops.import_anim.bvh(filepath=path, update_scene_fps=True, update_scene_duration=True, use_fps_scale=False)
    else:
        bpy.ops.import_scene.gltf(filepath=path)


def y_up(v):
    return [v[0], v[2], -v[1]]


def inspect(times):
    scene = bpy.context.scene
    armatures = [o for o in scene.objects if o.type == "ARMATURE"]
    meshes = [o for o in scene.objects if o.type == "MESH"]
    actions = list(bpy.data.actions)
    fps = scene.render.fps / scene.render.fps_base
    report = {
        "armatures": [{"name": a.name, "bones": [b.name for b in a.data.bones]} for a in armatures],
        "mesh_vertices": [len(m.data.vertices) for m in meshes],
        "mesh_skinned_to": [[mod.object.name for mod in m.modifiers if mod.type == "ARMATURE" and mod.object] for m in meshes],
        "actions": [{"name": a.name, "frame_range": list(a.frame_range)} for a in actions],
        "fps": fps,
        "joints": {},
    }
    if armatures and actions:
        armature = armatures[0]
        first = actions[0].frame_range[0]
        for t in times:
            frame = first + t * fps
            scene.frame_set(int(frame), subframe=frame - int(frame))
            bpy.context.view_layer.update()
            for bone in armature.pose.bones:
                head = armature.matrix_world @ bone.head
                report["joints"].setdefault(bone.name, []).append(y_up(head))
    return report


def main():
    path, out, times = parse_args()
    import_motion(path)
    with open(out, "w") as f:
        json.dump(inspect(times), f)


main()
