"""Import a compose output into Blender and check that its readers load every instance's
animation and velocities. Runs on Blender's own Python (Blender 5.0 as a module):

    python3 -m venv /tmp/bpy && /tmp/bpy/bin/pip install bpy
    /tmp/bpy/bin/python scripts/blender_import_check.py OUT.usda [--frames 10 11]

It imports OUT.usda with Blender's USD importer (bpy.ops.wm.usd_import) into an empty
scene, evaluates every imported instance at each --frames, and prints how many instance-frames
have the `velocity` attribute Blender reads from USD's `velocities` (what its motion blur
uses), how many of those move, and whether the points change between the frames (the
animation came through the mesh sequence cache). It exits 1 when an instance lacks either.
"""

from __future__ import annotations

import argparse
import sys

import bpy
import numpy as np


def vectors(mesh, name: str, domain_size: int) -> np.ndarray:
    flat = np.zeros(domain_size * 3)
    if name == "position":
        mesh.vertices.foreach_get("co", flat)
    else:
        mesh.attributes[name].data.foreach_get("vector", flat)
    return flat.reshape(-1, 3)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output")
    parser.add_argument("--frames", type=int, nargs="+", default=[10, 11])
    args = parser.parse_args(sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else None)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if bpy.ops.wm.usd_import(filepath=args.output) != {"FINISHED"}:
        print(f"{args.output}: Blender's USD importer failed")
        return 1
    scene = bpy.context.scene
    # The instances: meshes under /MotionGraph/Instances (the input stage's own meshes,
    # a ground say, come in too through the output's sublayer).
    meshes = [
        o
        for o in scene.objects
        if o.type == "MESH" and o.parent is not None and o.parent.name == "Instances"
    ]
    with_velocity = moving = 0
    positions: dict[str, list[np.ndarray]] = {o.name: [] for o in meshes}
    for frame in args.frames:
        scene.frame_set(frame)
        graph = bpy.context.evaluated_depsgraph_get()
        for o in meshes:
            evaluated = o.evaluated_get(graph)
            mesh = evaluated.to_mesh()
            count = len(mesh.vertices)
            positions[o.name].append(vectors(mesh, "position", count))
            if "velocity" in mesh.attributes:
                with_velocity += 1
                moving += bool(np.abs(vectors(mesh, "velocity", count)).max() > 0)
            evaluated.to_mesh_clear()
    animated = sum(not np.array_equal(p[0], p[-1]) for p in positions.values())
    total = len(meshes) * len(args.frames)
    print(
        f"{args.output}: {len(meshes)} instances imported; {with_velocity} of {total} "
        f"instance-frames have a velocity attribute ({moving} moving); {animated} of "
        f"{len(meshes)} move between frames {args.frames[0]} and {args.frames[-1]}"
    )
    return 0 if meshes and with_velocity == total and animated == len(meshes) else 1


if __name__ == "__main__":
    sys.exit(main())
