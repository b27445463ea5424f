# SPDX-License-Identifier: GPL-3.0-or-later
"""A target object that holds a second character beside the one the markers
are on: the wrap leaves the unmarked one out and the operator's job says so
(``Wrap onto Target`` reports ``job.warnings``)."""

from dmtest import farthest_points
import numpy as np

from deformation_morph.core.primitives import CAT, DOG, creature


def test_an_unmarked_piece_of_the_target_is_left_out_and_warned_of(ext):
    scene, correspond = ext.services.correspond_scene, ext.services.correspond
    Vc, Fc = creature(CAT, resolution=1)
    Vd, Fd = creature(DOG, resolution=1)
    beside = Vd + [0, 0, 1.5 * np.ptp(Vd[:, 2])]
    cat = ext.bridge.mesh.new_mesh_object("Cat", Vc, Fc)
    dog = ext.bridge.mesh.new_mesh_object("Dog", Vd, Fd)
    dogs = ext.bridge.mesh.new_mesh_object("Dogs", np.vstack([Vd, beside]),
                                           np.vstack([Fd, Fd + len(Vd)]))
    for k, i in enumerate(farthest_points(Vc, 30)):
        for ob in (cat, dog, dogs):
            ext.bridge.markers.add_marker(ob, f"marker.{k:03d}", int(i))
    options = scene.options_from_settings(cat.dmorph_correspond)
    alone_job, both_job = scene.prepare(cat, dog, options), scene.prepare(cat, dogs, options)
    alone, both = correspond.run(alone_job), correspond.run(both_job)

    diag = np.linalg.norm(np.ptp(Vd, axis=0))
    assert np.abs(both.vertices - alone.vertices).max() < 1e-4 * diag
    assert both.report["pieces_left"] == 1
    assert [w for w in both_job.warnings if "hold no marker" in w] == [
        both.report["warnings"][0]]
    assert not any("hold no marker" in w for w in alone_job.warnings)
    # Accepted again (a live refresh of the same job): said once.
    correspond.accept(both_job, both)
    assert sum("hold no marker" in w for w in both_job.warnings) == 1
