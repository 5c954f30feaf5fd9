"""Lights touching geometry (issue 12): render what Cycles renders and say so once, naming
the light and the object it touches; a light just off the surface is not affected."""
import bpy
import pytest
import scenes as S


def _room(light_z, kind):
    sc = S.new_scene((48, 36))
    w = S.diffuse_material("W", (0.8, 0.8, 0.8))
    S.add_plane(10, w, z=0.0)
    if kind == 'disk_on_ceiling':
        S.add_mesh("Ceiling", [(-5, -5, 3), (5, -5, 3), (5, 5, 3), (-5, 5, 3)], [(3, 2, 1, 0)], w)
        S.add_light('AREA', (0.3, 0.2, light_z), 300.0, shape='DISK', size=1.0)
    elif kind == 'point_on_pole':
        # The point light on the bottom pole vertex of a UV sphere (the cathedral's lamps).
        bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(0, 0, 3.0), segments=32, ring_count=16)
        bpy.context.active_object.data.materials.append(w)
        S.add_light('POINT', (0, 0, light_z), 500.0)
    elif kind == 'area_half_in_wall':
        # A wall 0.2 m thick whose face is the plane x = 0; a square light centred on that plane,
        # facing down, half inside the wall.
        S.add_box("Wall", (0.2, 10.0, 4.0), (-0.1, 0.0, 2.0), w)
        S.add_light('AREA', (0.0, 0.0, light_z), 300.0, shape='SQUARE', size=1.0)
    S.add_camera((3.0, -7.0, 4.0), (0.0, 0.0, 0.5), lens=28)
    return sc


#: The integrators of both kinds of light: point lights (the 2005 ones) and the emitters
#: themselves (sampled, so given samples enough for a per-pixel comparison).
INTEGRATORS = {'POINTS_REFERENCE': {}, 'LIGHTCUTS': {}, 'STOCHASTIC': dict(samples=64, adaptive_threshold=0.0)}


def _render(sc, integrator='POINTS_REFERENCE'):
    settings = INTEGRATORS[integrator]
    lc = S.rgb(S.render_lightcuts(sc, integrator, **settings))
    cy = S.rgb(S.render_cycles(sc, samples=256, box_filter=bool(settings)))
    return lc, cy


@pytest.mark.parametrize("kind,on,off,leak", [
    # Cycles' rays end at the light and mostly meet what it lies on: it leaves 0.4% (pole) and
    # 11% (coplanar disk, rounding) of the light through; the engine blocks it fully.
    ("point_on_pole", 2.0, 1.999, 0.01),
    ("disk_on_ceiling", 3.0, 2.999, 0.15),
])
def test_light_on_a_surface_is_blocked_by_it_as_in_cycles(addon, kind, on, off, leak):
    lc_off, cy_off = _render(_room(off, kind))
    assert abs(lc_off.mean() / cy_off.mean() - 1.0) < 0.02  # 1 mm off: not touching, as before
    assert not any("touches" in w for w in addon.engine.LAST_STATS["warnings"])
    for integrator in INTEGRATORS:
        lc, cy = _render(_room(on, kind), integrator)
        unblocked = cy_off.mean()
        assert cy.mean() < leak * unblocked  # what Cycles renders
        assert abs(lc.mean() - cy.mean()) <= leak * unblocked, (integrator, lc.mean(), cy.mean(), unblocked)
        touches = [w for w in addon.engine.LAST_STATS["warnings"] if "touches" in w]
        assert len(touches) == 1 and "light 'Light' touches object" in touches[0], touches


@pytest.mark.parametrize("integrator", sorted(INTEGRATORS))
def test_area_light_half_inside_a_wall_matches_cycles(addon, integrator):
    lc, cy = _render(_room(2.5, 'area_half_in_wall'), integrator)
    assert abs(lc.mean() / cy.mean() - 1.0) < 0.03, (lc.mean(), cy.mean())
    # The room side is lit, the far side of the wall (x < -0.2) dark in both.
    lit = cy.sum(-1) > 0.05 * cy.sum(-1).max()
    assert (lc.sum(-1)[lit] > 0).mean() > 0.97
