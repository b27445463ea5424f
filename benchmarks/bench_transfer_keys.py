# SPDX-License-Identifier: GPL-3.0-or-later
"""Transfer Shape Keys in Blender (``services.transfer_scene``) beside the core alone.

The made humanoid (``core.humanoid``) at resolution 1.5 (9,623 vertices)
carries ``--keys`` shape keys (default 100: the frames of its walk, skinned),
each driven by a custom property of the source; they are transferred onto
the humanoid at resolution 2.15 (20,262 vertices, another tessellation) by
the operator's own path: read and check (keys, settings, drivers, markers:
60 well-spread vertex pairs as ``marker.*`` groups), compute (the wrap, the
factor, every key in one batched solve), write (keys, settings, drivers,
the record). Beside it, in the same process, the reference: the core alone
on the same arrays (``TransferSetup.build`` and ``transfer``), so what the
Blender side costs is the difference. Then a re-run (the keys updated, not
made) is timed too. Both use ``--quality`` (default fast: the wrap is the
core's time, measured by ``bench_transfer.py``).

    .venv/5.0/bin/python benchmarks/bench_transfer_keys.py [--keys 100] [--quality fast]
"""

import argparse
import time

import numpy as np

from bench_transfer import character_markers  # the made characters' markers, one way


def enable_extension():
    """The checkout enabled in bpy, every module imported (``ext.services.transfer_scene``)."""
    from deformation_morph.develop import enable_checkout
    from deformation_morph.extension import import_all

    return import_all(enable_checkout(prefix="dmorph-bench-", cleanup=True))


def made_scene(ext, keys):
    """Source and target objects, the source's keys and drivers, the markers;
    returns (source, target, arrays for the core)."""
    import bpy

    humanoid = ext.core.humanoid
    source_model = humanoid.humanoid(resolution=1.5)
    target_model = humanoid.humanoid(resolution=2.15)
    V = source_model.V_rest
    markers = character_markers(V, target_model.V_rest)
    poses = np.stack([source_model.posed(p)
                      for p in humanoid.walk_animation(source_model.skeleton, keys)])

    mesh, shape_keys, bm_markers = ext.bridge.mesh, ext.bridge.shape_keys, ext.bridge.markers
    source = mesh.new_mesh_object("Source", V, source_model.F)
    target = mesh.new_mesh_object("Target", target_model.V_rest, target_model.F)
    for k, (a, b) in enumerate(markers):
        bm_markers.add_marker(source, f"marker.{k:03d}", int(a))
        bm_markers.add_marker(target, f"marker.{k:03d}", int(b))
    shape_keys.ensure_basis(source)
    key_id = None
    for k, P in enumerate(poses):
        name = f"walk.{k:03d}"
        shape_keys.write_key(source, name, P)
        source[f"w{k}"] = 0.0
        key_id = source.data.shape_keys
        fc = key_id.driver_add(f'key_blocks["{name}"].value')
        var = fc.driver.variables.new()
        var.targets[0].id = source
        var.targets[0].data_path = f'["w{k}"]'
        fc.driver.type = 'AVERAGE'
    bpy.context.view_layer.update()
    arrays = (V, source_model.F, target_model.V_rest, target_model.F, markers, poses)
    return source, target, arrays


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--keys", type=int, default=100)
    parser.add_argument("--quality", choices=("fast", "accurate"), default="fast")
    args = parser.parse_args()
    ext = enable_extension()
    scene, transfer = ext.services.transfer_scene, ext.services.transfer
    core = ext.core.transfer
    source, target, (Vs, Fs, Vt, Ft, markers, poses) = made_scene(ext, args.keys)
    options = transfer.TransferOptions(quality=args.quality)
    print(f"{len(Vs):,} -> {len(Vt):,} vertices, {args.keys} keys with a driver each, "
          f"{args.quality} wrap\n")

    t0 = time.perf_counter()
    setup = core.TransferSetup.build(Vs, Fs, Vt, Ft, markers, wrap_options=options.wrap_options())
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    setup.transfer(poses)
    t_solve = time.perf_counter() - t0
    core_total = t_build + t_solve

    rows = []
    for label in ("first run (keys made)", "re-run (keys updated)"):
        t0 = time.perf_counter()
        job = scene.prepare(source, target, options)
        t_prepare = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = scene.run(job)
        t_run = time.perf_counter() - t0
        t0 = time.perf_counter()
        written = scene.write(job, result)
        t_write = time.perf_counter() - t0
        rows.append((label, t_prepare, t_run, t_write, written))

    print(f"{'':24s} {'read+check':>11s} {'compute':>9s} {'write':>8s} {'all told':>9s}")
    print(f"{'core alone (reference)':24s} {'—':>11s} {core_total:8.2f}s {'—':>8s} "
          f"{core_total:8.2f}s   (set-up {t_build:.2f} s, {args.keys} keys {t_solve:.2f} s)")
    for label, t_prepare, t_run, t_write, written in rows:
        total = t_prepare + t_run + t_write
        print(f"{label:24s} {t_prepare:10.2f}s {t_run:8.2f}s {t_write:7.2f}s {total:8.2f}s   "
              f"({len(written['created'])} made, {len(written['updated'])} updated, "
              f"{written['drivers']} drivers)")
    first = rows[0]
    overhead = first[1] + first[3]
    print(f"\nThe Blender side (read + write) on the first run: {overhead:.2f} s, "
          f"{100 * overhead / (first[1] + first[2] + first[3]):.0f} % of the whole; "
          f"aim of issue 14 (100 keys of a 20k character under 10 s all told): "
          f"{'MET' if first[1] + first[2] + first[3] < 10 else 'MISSED'}")


if __name__ == "__main__":
    main()
