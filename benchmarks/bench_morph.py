# SPDX-License-Identifier: GPL-3.0-or-later
"""Timings of the linear morph (eq. 1-3) and its rig, beside bare references.

``make bench`` runs it. Two meshes:

* SCAPE (12,500 vertices / 25,000 triangles) from ``../shared/data/scape``:
  mesh000 is the template, the other poses are models. Skipped with a
  message when the research data is absent (it is not redistributable).
* A procedural creature (:func:`core.primitives.creature`) at subdivision
  level 5: about 199k vertices, the "about 160k" mesh of the goals, a bit
  larger; other creatures of the same level are its models.

For each: deformation matrices (Sumner's normal method, and the paper's
smooth eq. 1 on SCAPE), the reconstruction factorisation, one morph solve
(3 columns), a 20-slider rig (``core.morph.slider_deltas``, and in Blender
the whole ``build_rig`` writing 20 shape keys with drivers); beside them, in
the same run, a bare factor + solve of the same matrix with cholespy called
directly and with scipy's SuperLU (``core.solve`` backend "scipy"), and a
plain numpy linear blend of the vertices. Every figure is the best of
``--repeats`` runs. The issue's goals are printed at the end, met or not.

    .venv/5.0/bin/python benchmarks/bench_morph.py [--repeats 3] [--no-blender]
"""

import argparse
import importlib
import os
import pathlib
import sys
import time

import numpy as np
from timing import best_of

REPO = pathlib.Path(__file__).resolve().parent.parent
SCAPE = pathlib.Path(os.environ.get("DMORPH_SHARED_DATA", REPO.parent / "shared" / "data")) / "scape"
EXTENSION_ID = "deformation_morph"
MODULE = f"bl_ext.dev.{EXTENSION_ID}"
# Millisecond figures (solves) are the best of this many runs at least: on
# shared cores a best of 10 is often a busy moment, not the solve.
MS_REPEATS = 200


class Table:
    """Rows of (section, what, seconds, note) printed as one aligned table."""

    def __init__(self):
        self.rows = []
        self.figures = {}

    def add(self, section, what, seconds, note="", key=None):
        self.rows.append((section, what, seconds, note))
        if key:
            self.figures[key] = seconds
        print(f"  {what:<58s} {_fmt(seconds):>10s}  {note}", flush=True)

    def section(self, title):
        print(f"\n{title}", flush=True)


def _fmt(seconds):
    if seconds is None:
        return "-"
    if seconds < 1e-3:
        return f"{seconds * 1e6:.0f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:.1f} ms"
    return f"{seconds:.2f} s"


def load_modules(use_blender):
    """The extension's modules: through Blender's loader when bpy is wanted
    (so the Blender rig can be timed), otherwise the plain package."""
    if use_blender:
        from deformation_morph.develop import enable_checkout

        enable_checkout(prefix="dmorph-bench-", cleanup=True)
        root = MODULE
    else:
        root = EXTENSION_ID
    names = ["core.deformation", "core.reconstruct", "core.morph", "core.solve", "core.blend",
             "core.meshfile", "core.primitives"]
    mods = {n.split(".")[-1]: importlib.import_module(f"{root}.{n}") for n in names}
    if use_blender:
        try:
            mods["rig"] = importlib.import_module(f"{root}.services.rig")
            mods["sliders"] = importlib.import_module(f"{root}.services.sliders")
            mods["mesh_io"] = importlib.import_module(f"{root}.bridge.mesh")
            mods["shape_keys"] = importlib.import_module(f"{root}.bridge.shape_keys")
        except ImportError as error:
            print(f"(the Blender rig is not importable, its timing is skipped: {error})")
    return mods


def slider_fields(mods, V, F, n_sliders):
    """ω fields of ``n_sliders`` sliders: global ones and height ramps, as a
    user would mix them (the kind does not change the cost)."""
    blend = mods["blend"]
    fields = []
    for s in range(n_sliders):
        if s % 3 == 0:
            fields.append(np.ones(len(F)))
        else:
            lo = (s % 5) / 10.0
            fields.append(blend.omega_axis_ramp(V, F, "ZXY"[s % 3], lo, lo + 0.4))
    return np.stack(fields)


def bench_mesh(mods, table, label, T, F, models, args, smooth=False, blender=False):
    """Every measurement for one template ``T`` (n,3), triangles ``F`` and
    ``models`` (k, n, 3)."""
    deformation, reconstruct, morph, solve = (mods[k] for k in
                                              ("deformation", "reconstruct", "morph", "solve"))
    r = args.repeats
    n, m, k = len(T), len(F), len(models)
    table.section(f"== {label}: {n:,} vertices, {m:,} triangles, {k} model(s) ==")
    key = label.split()[0].lower()

    # Deformation matrices, and where their time goes.
    t, _ = best_of(lambda: deformation.deformation_matrices(T, models[0], F, "normal"), r)
    table.add(label, "Q, normal method (Sumner), one model", t, key=f"{key}.q_normal")
    frames = deformation.normal_frames(T, F)
    t, _ = best_of(lambda: deformation.normal_frames(models[0], F), r)
    table.add(label, "  of which: normal frames of one mesh", t)
    t, _ = best_of(lambda: deformation.invert_frames(frames), r)
    table.add(label, "  of which: invert_frames of the template's frames", t,
              key=f"{key}.invert_frames")
    t_all, Q = best_of(lambda: np.stack([deformation.deformation_matrices(T, M, F, "normal")
                                         for M in models]), 1)
    table.add(label, f"Q, normal method, all {k} models", t_all)
    if smooth:
        t, _ = best_of(lambda: deformation.deformation_matrices(T, models[0], F, "smooth",
                                                               w_s=1.0), max(1, r - 1))
        table.add(label, "Q, smooth eq. 1 (w_s = 1), one model", t,
                  f"factor + solve of a {3 * m:,}-unknown SPD system", key=f"{key}.q_smooth")

    # Reconstruction: the factorisation as the morph makes it, then bare.
    def build():
        reconstruct.clear_cache()
        return reconstruct.reconstructor_for(F, n)

    t_factor, rec = best_of(build, r)
    table.add(label, f"reconstruction factor (Reconstructor, {solve.default_backend()})",
              t_factor, "D, components, DᵀD, pins, factor, RHS operator", key=f"{key}.factor")
    L = system_matrix(rec)
    nf = L.shape[0]
    rng = np.random.default_rng(0)
    B = rng.standard_normal((nf, 3))
    bare = {}
    try:
        import cholespy

        coo = L.tocoo()
        rows = np.ascontiguousarray(coo.row, dtype=np.int32)
        cols = np.ascontiguousarray(coo.col, dtype=np.int32)
        vals = np.ascontiguousarray(coo.data, dtype=np.float64)
        t, raw = best_of(lambda: cholespy.CholeskySolverD(nf, rows, cols, vals,
                                                          cholespy.MatrixType.COO), r)
        table.add(label, "bare factor: cholespy called directly", t, key=f"{key}.bare_factor")
        X = np.empty_like(B)
        t, _ = best_of(lambda: raw.solve(B, X), max(r, MS_REPEATS))
        table.add(label, "bare solve, 3 columns: cholespy directly", t, key=f"{key}.bare_solve")
        bare["cholespy"] = t
    except ImportError:
        table.add(label, "bare factor: cholespy", None, "cholespy not installed")
    if n <= args.scipy_max_vertices:
        t, lu = best_of(lambda: solve.factorize(L, backend="scipy"), max(1, r - 1))
        table.add(label, "bare factor: scipy SuperLU (core.solve 'scipy')", t,
                  key=f"{key}.scipy_factor")
        t, _ = best_of(lambda: lu.solve(B), max(r, 5))
        table.add(label, "bare solve, 3 columns: scipy SuperLU", t, key=f"{key}.scipy_solve")
    else:
        table.add(label, "bare factor: scipy SuperLU", None,
                  f"skipped above {args.scipy_max_vertices:,} vertices (--scipy-max-vertices)")

    # One morph: blended matrices -> target edges -> vertices (3 columns).
    w = 0.5
    E = deformation.edge_matrices(T, F)
    # The edges as core.morph and core.parts make them (deformed_edges: read in
    # place); the same numbers C-ordered (m, 3, 2) cost one copy more.
    edges = reconstruct.deformed_edges(w * Q[0] + (1 - w) * np.eye(3), E)
    reference = T + w * (models[0] - T)
    t_solve, _ = best_of(lambda: rec.solve(edges, reference), max(r, MS_REPEATS))
    table.add(label, "morph solve, 3 columns (Reconstructor.solve)", t_solve,
              "Dᵀe, solve, centroid shift", key=f"{key}.morph_solve")
    edges_c = np.ascontiguousarray(edges)
    t, _ = best_of(lambda: rec.solve(edges_c, reference), max(r, MS_REPEATS))
    table.add(label, "  the same from C-ordered (m, 3, 2) edges", t, "one copy into (m, 2, 3)")
    profile_morph_solve(table, label, key, rec, edges, reference, max(r, MS_REPEATS))
    t, _ = best_of(lambda: morph.morph(T, F, models[:1], [w]), r)
    table.add(label, "whole morph of one model at ω = 0.5 (core.morph.morph, warm)", t,
              "Q + blend + solve", key=f"{key}.morph_whole")

    # The rig: 20 sliders over the models (repeats: one model in several fields).
    s = args.sliders
    slider_models = models[np.arange(s) % k]
    fields = slider_fields(mods, T, F, s)
    # On a big mesh one run each: the rig is minutes there, and not a goal.
    r_rig = r if n <= 50_000 else 1
    t_warm, deltas = best_of(lambda: morph.slider_deltas(T, F, slider_models, fields), r_rig)
    table.add(label, f"{s}-slider rig, core.morph.slider_deltas (factor cached)", t_warm,
              "Q of every slider's model + one 3s-column solve", key=f"{key}.rig_warm")
    if n <= 50_000:
        t_cold, _ = best_of(lambda: morph.slider_deltas(T, F, slider_models, fields), r,
                            setup=reconstruct.clear_cache)
        table.add(label, f"{s}-slider rig, slider_deltas from scratch (factor too)", t_cold,
                  key=f"{key}.rig_cold")
    # Check the rig is the morph it claims to be before timing anything else.
    omega = np.linspace(0.2, 0.8, s)
    if n <= 50_000:
        x_rig = T + np.einsum("s,sni->ni", omega, deltas)
        x_ref = morph.morph(T, F, slider_models, omega[:, None] * fields)
        err = np.abs(x_rig - x_ref).max() / np.linalg.norm(np.ptp(T, axis=0))
        print(f"  (check: rig at random ω vs a direct morph: {err:.1e} of the diagonal)")
        if err > 1e-8:
            print("  WARNING: the rig is not the morph it claims to be")

    # The linear blend a shape-key rig of the raw models would play.
    diffs = slider_models - T
    t, _ = best_of(lambda: T + np.einsum("s,sni->ni", omega, diffs), max(r, 5))
    table.add(label, f"numpy linear vertex blend of {s} models", t, key=f"{key}.linear20")
    t, _ = best_of(lambda: (1 - w) * T + w * models[0], max(r, 5))
    table.add(label, "numpy linear vertex blend of one model", t, key=f"{key}.linear1")

    if blender and "rig" in mods:
        bench_blender_rig(mods, table, label, key, T, F, models, s, r)
    return deltas


def system_matrix(rec):
    """The SPD matrix a :class:`Reconstructor` factors, for the bare runs.

    Taken from the reconstructor when it keeps it (``L``, or ``L_free`` in the
    first version, which cut the pinned rows out); otherwise rebuilt the way
    it builds it: ``DᵀD`` with the pinned vertices' rows and columns replaced
    by a unit diagonal.
    """
    import scipy.sparse as sp

    for name in ("L", "L_free"):
        if getattr(rec, name, None) is not None:
            return sp.csc_matrix(getattr(rec, name))
    keep = np.zeros(rec.n)
    keep[rec.free] = 1.0
    K = sp.diags(keep)
    return (K @ (rec.D.T @ rec.D) @ K + sp.diags(1.0 - keep)).tocsc()


def profile_morph_solve(table, label, key, rec, edges, reference, repeats):
    """Where one ``Reconstructor.solve`` spends its time, step by step.

    Uses the reconstructor's internals (the pinned n x n system whose
    right-hand side also places every piece, see ``core/reconstruct.py``);
    if they change, the breakdown is reported as skipped, not timed wrongly.
    """
    if not all(hasattr(rec, a) for a in ("_rhs", "_mean", "_pinned_means", "_shift")):
        print("  (solve breakdown skipped: the Reconstructor's internals changed)")
        return
    B = rec._rhs(edges[None])
    scratch = B.copy()  # the one-piece path adds in place, as the solve does

    def place_general():
        delta = rec._mean @ reference - rec._pinned_means @ B
        return B + rec._shift @ delta

    def place_whole():
        delta = rec._mean_row @ reference - rec._pinned_means[0] @ B
        scratch[rec._shift_rows] += rec._shift_values[:, None] * delta
        return scratch

    # The path the solve takes: one piece holding every vertex, or the general one.
    whole = getattr(rec, "_whole", False) and hasattr(rec, "_shift_rows")
    place = ("  of which: place the piece (one piece: two dot products, a few rows)",
             place_whole) if whole else \
        ("  of which: place the pieces (general path: centroids from the RHS, shift)",
         place_general)
    steps = [
        ("  of which: right-hand side Dᵀe (one (n, 2m) CSC product, edges in place)",
         lambda: rec._rhs(edges[None])),
        place,
        ("  of which: factor.solve through core.solve", lambda: rec.factor.solve(B)),
    ]
    for what, fn in steps:
        t, _ = best_of(fn, repeats)
        table.add(label, what, t)


def bench_blender_rig(mods, table, label, key, T, F, models, n_sliders, repeats):
    """The whole Build Rig in Blender: read the template, solve, write keys and drivers."""
    import bpy

    rig, sliders, mesh_io, shape_keys = (mods[k] for k in
                                         ("rig", "sliders", "mesh_io", "shape_keys"))
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = mesh_io.new_mesh_object("Template", T, F)
    shape_keys.ensure_basis(ob)
    k = len(models)
    for j, M in enumerate(models):
        shape_keys.write_key(ob, f"model{j:02d}", M)
    for s in range(n_sliders):
        sliders.add_slider(ob, f"s{s:02d}", model_key=f"model{s % k:02d}")
    mods["reconstruct"].clear_cache()
    start = time.perf_counter()
    result = rig.build_rig(ob)
    first = time.perf_counter() - start
    table.add(label, f"Blender build_rig, {n_sliders} sliders, first build", first,
              f"{len(result.keys)} shape keys + drivers written", key=f"{key}.blender_first")
    t, _ = best_of(lambda: rig.build_rig(ob), repeats)
    table.add(label, f"Blender build_rig, {n_sliders} sliders, rebuild", t,
              "factor cached", key=f"{key}.blender_rebuild")
    # The rig plays: slider values set -> the evaluated mesh.
    for s, slider in enumerate(ob.dmorph.sliders):
        ob[slider.prop_name] = 0.5 if s == 0 else 0.0
    dg = bpy.context.evaluated_depsgraph_get()

    prop = ob.dmorph.sliders[0].prop_name
    values = iter(np.linspace(0.3, 0.7, 1000))

    def evaluate():
        ob[prop] = float(next(values))
        ob.update_tag()  # a custom property set from Python does not tag the object itself
        dg.update()
        ev = ob.evaluated_get(dg)
        me = ev.to_mesh()
        co = np.empty(3 * len(me.vertices), dtype=np.float32)
        me.attributes["position"].data.foreach_get("vector", co)
        ev.to_mesh_clear()
        return co

    t, _ = best_of(evaluate, max(repeats, 5))
    table.add(label, "Blender: change a slider, evaluate the mesh", t,
              "what dragging costs per redraw", key=f"{key}.blender_eval")


def scape_meshes(mods, limit):
    """(T, F, models) from the SCAPE folder, or None when it is absent."""
    files = sorted(SCAPE.glob("mesh[0-9][0-9][0-9].off"))
    if len(files) < 2:
        return None
    meshfile = mods["meshfile"]
    template = meshfile.read_mesh(files[0])
    F, _ = template.triangles()
    models = [meshfile.read_mesh(p).V for p in files[1:limit + 1]]
    return template.V, F, np.stack(models)


def creature_meshes(mods, resolution, n_models):
    """The cat as template and ``n_models`` creatures between dog and horse."""
    prims = mods["primitives"]
    from dataclasses import fields, replace

    T, F = prims.creature(prims.CAT, resolution=resolution)
    models = []
    for j in range(n_models):
        t = j / max(n_models - 1, 1)
        mix = {f.name: (1 - t) * getattr(prims.DOG, f.name) + t * getattr(prims.HORSE, f.name)
               for f in fields(prims.CreatureParams) if f.name != "resolution"}
        V, F_j = prims.creature(replace(prims.CAT, resolution=resolution, **mix))
        assert np.array_equal(F, F_j)
        models.append(V)
    return T, F, np.stack(models)


def goals(table, args):
    """Print the issue's goals with the measured figures and whether each is met."""
    f = table.figures
    print("\n== Goals (issue 2) ==")
    rows = []

    def goal(text, value, limit, detail):
        if value is None:
            rows.append((text, "not measured", detail))
            return
        rows.append((text, "MET" if value < limit else "MISSED", detail))

    for key, name in (("scape", "SCAPE"), ("creature", "creature")):
        if f"{key}.morph_solve" in f and f"{key}.bare_solve" in f:
            ratio = f[f"{key}.morph_solve"] / f[f"{key}.bare_solve"]
            goal(f"{name}: one morph solve within 2x the bare solve", ratio, 2.0,
                 f"{_fmt(f[f'{key}.morph_solve'])} vs {_fmt(f[f'{key}.bare_solve'])} "
                 f"= {ratio:.2f}x")
    if "scape.rig_cold" in f:
        goal("SCAPE: 20-slider rig under 1 s (core, from scratch)", f["scape.rig_cold"], 1.0,
             _fmt(f["scape.rig_cold"]))
        goal("SCAPE: 20-slider rig under 1 s (core, factor cached)", f["scape.rig_warm"], 1.0,
             _fmt(f["scape.rig_warm"]))
    if "scape.blender_first" in f:
        goal("SCAPE: 20-slider rig under 1 s (Blender build_rig, first)",
             f["scape.blender_first"], 1.0, _fmt(f["scape.blender_first"]))
        goal("SCAPE: 20-slider rig under 1 s (Blender build_rig, rebuild)",
             f["scape.blender_rebuild"], 1.0, _fmt(f["scape.blender_rebuild"]))
    if "creature.factor" in f:
        goal("~160k mesh factored in under 10 s", f["creature.factor"], 10.0,
             _fmt(f["creature.factor"]) + f" ({args.creature_vertices:,} vertices)")
        goal("~160k mesh solved in under 0.1 s (3 columns)", f["creature.morph_solve"], 0.1,
             _fmt(f["creature.morph_solve"]))
    width = max(len(r[0]) for r in rows) if rows else 0
    for text, verdict, detail in rows:
        print(f"  {text:<{width}s}  {verdict:<7s} {detail}")
    return all(r[1] == "MET" for r in rows)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3, help="best of N (default 3)")
    p.add_argument("--sliders", type=int, default=20)
    p.add_argument("--resolution", type=int, default=5,
                   help="creature subdivision level (5: ~199k vertices)")
    p.add_argument("--creature-models", type=int, default=4)
    p.add_argument("--scape-models", type=int, default=9)
    p.add_argument("--scipy-max-vertices", type=int, default=250_000,
                   help="skip SuperLU above this size (it is the slow reference)")
    p.add_argument("--no-blender", action="store_true", help="skip the bpy rig timings")
    p.add_argument("--blender-creature", action="store_true",
                   help="also time the Blender rig on the big creature (slow to set up)")
    p.add_argument("--no-scape", action="store_true")
    p.add_argument("--no-creature", action="store_true")
    args = p.parse_args(argv)

    use_blender = not args.no_blender
    try:
        mods = load_modules(use_blender)
    except ImportError as error:
        print(f"(bpy not importable, Blender timings skipped: {error})")
        use_blender = False
        mods = load_modules(False)
    import scipy
    try:
        import cholespy
        chol = getattr(cholespy, "__version__", "installed")
    except ImportError:
        chol = "absent"
    print(f"numpy {np.__version__}, scipy {scipy.__version__}, cholespy {chol}, "
          f"{os.cpu_count()} CPU(s); best of {args.repeats}")
    table = Table()
    args.creature_vertices = 0
    if not args.no_scape:
        scape = scape_meshes(mods, args.scape_models)
        if scape is None:
            print(f"\n(SCAPE not found in {SCAPE}: its part is skipped; the data is "
                  "research-only and not in the repository)")
        else:
            bench_mesh(mods, table, "SCAPE", *scape, args, smooth=True, blender=use_blender)
    if not args.no_creature:
        start = time.perf_counter()
        T, F, models = creature_meshes(mods, args.resolution, args.creature_models)
        args.creature_vertices = len(T)
        print(f"\n(creature meshes made in {time.perf_counter() - start:.1f} s)")
        bench_mesh(mods, table, f"creature (level {args.resolution})", T, F, models, args,
                   blender=use_blender and args.blender_creature)
    goals(table, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
