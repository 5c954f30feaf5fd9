"""The viewport's copy of the scene, kept up to date from the depsgraph's `updates` (Blender's
main thread: everything here reads bpy).

The first sync exports everything, as a final render does. Afterwards only what changed is read
again, and each part carries a version so that the render thread rebuilds only what depends on it:

- a moved or edited light: that light's points are exported again and written in place into the
  light arrays (area lights and suns draw their samples from one random sequence in scene order,
  so a change to one of them exports those few again, in order); the arrays equal a full export's;
- a moved object: its cached local geometry is transformed again (nothing read from Blender);
  an edited one is read again (`export.mesh.forget_objects`);
- a material: the materials are read again (geometry from the cache), and emissive meshes
  re-sampled;
- the world: exported again; a world that needs the Cycles bake first gets an in-process
  stand-in (`export.world_preview`) while the bake runs on a thread of its own;
- objects added, deleted, hidden or shown, an instancer moved: everything again (geometry from
  the cache);
- the settings (`scene.lightcuts`): what they feed is exported again.

Anything the incremental path cannot prove equal to a full export falls back to the full export
of that part.
"""
import json
from collections import Counter
from dataclasses import dataclass, replace
from functools import partial
from types import SimpleNamespace

import bpy
import numpy as np

from ..export import emitters as emitters_mod
from ..export import lights as lights_mod
from ..export import world as world_mod
from ..export import world_preview
from ..export.emission import emissive_lights
from ..export.lights import export_lights
from ..export.mesh import MESH_TYPES, export_meshes, forget_objects
from ..export.world_key import world_fingerprint
from ..pipeline import SceneArrays
from ..settings import Settings

#: The per-point arrays of a LightExport (the rest describes the lights' sources).
POINT_COLUMNS = ("kind", "position", "normal", "intensity", "spot_cos_half", "spot_smooth_inv", "cast_shadow",
                 "contact")
#: Settings each exported part depends on (a change to any other setting only re-renders).
LIGHT_SETTINGS = ("area_light_samples", "soft_light_samples", "seed")
EMISSION_SETTINGS = ("emission_samples", "seed")
WORLD_SETTINGS = ("environment_lights", "environment_resolution")
#: Width of the in-process world map a viewport shows until Cycles has baked the world (one sample
#: per pixel of the image box-filtered to it: tens of milliseconds for a 2k HDRI).
STAND_IN_WIDTH = 256


@dataclass(frozen=True)
class Snapshot:
    """The exported scene at one moment, as the render thread takes it. Arrays are never written
    after a snapshot holds them. Each version counts the changes of its part."""
    scene: SceneArrays
    settings: Settings
    geometry: int
    materials: int
    lights: int
    world: int
    settings_version: int
    error: str = None  # a scene that cannot be rendered (RenderError): what to show instead


@dataclass
class Changes:
    """What the depsgraph's updates touched."""
    moved: set  # mesh-like objects with a new transform
    edited: set  # mesh-like objects with new geometry
    lights: set  # light objects moved or edited
    materials: bool = False
    world: bool = False
    membership: bool = False  # objects added/removed/hidden, collections, instancers
    scene: bool = False

    def __bool__(self):
        return bool(self.moved or self.edited or self.lights or self.materials or self.world or self.membership
                    or self.scene)


def changes(updates):
    """Classify `depsgraph.updates` (an iterable of DepsgraphUpdate)."""
    c = Changes(set(), set(), set())
    for u in updates:
        idb = u.id
        if isinstance(idb, bpy.types.Object):
            if not (u.is_updated_transform or u.is_updated_geometry):
                continue  # shading only: a material it uses changed, seen as that material's update
            if idb.type == 'LIGHT':
                c.lights.add(idb.name)
            elif idb.type in MESH_TYPES:
                (c.edited if u.is_updated_geometry else c.moved).add(idb.name)
            elif idb.is_instancer or idb.instance_type != 'NONE':
                c.membership = True  # what it instances moved with it
        elif isinstance(idb, bpy.types.Light):
            light = bpy.data.lights.get(idb.name)  # the original: the update may carry the evaluated copy
            if light is not None:
                c.lights.update(o.name for o in bpy.data.user_map(subset={light}, value_types={'OBJECT'})[light])
        elif isinstance(idb, (bpy.types.Material, bpy.types.Image, bpy.types.Texture)):
            c.materials = True
            c.world |= isinstance(idb, bpy.types.Image)
        elif isinstance(idb, bpy.types.World):
            c.world = True
        elif isinstance(idb, bpy.types.Collection):
            c.membership = True
        elif isinstance(idb, bpy.types.Scene):
            c.scene = True
    return c


def _visible(depsgraph):
    """The evaluated objects the viewport shows (hidden ones are not in `depsgraph.objects`)."""
    return frozenset(o.name for o in depsgraph.objects)


def _world_fingerprint(world):
    if world is None:
        return None
    fp = world_fingerprint(world)[0] if getattr(world, "node_tree", None) is not None else None
    return json.dumps([world.name_full, tuple(world.color), fp], default=str)


class LightLayout:
    """Where each Blender light's points sit in an `export_lights` result, to replace them in place.

    `export_lights` writes every light that draws from the random sequence (area lights, suns,
    points and spots with a radius: the "sequenced" lights) in scene order, then one point per
    point or spot light without a radius (the "single" lights). A label of `source_names` is
    one light (or one instance of it). `singles`: the names export_lights wrote as single, or None
    to take the trailing one-point omni lights (without reading Blender: a one-point omni light
    draws nothing from the random sequence, so either block gives it the same point)."""

    def __init__(self, lx, singles=None):
        names = lx.source_names
        src = lx.source if lx.source is not None else np.zeros(len(lx), np.int32)
        order = np.argsort(src, kind='stable')
        bounds = np.searchsorted(src[order], np.arange(len(names) + 1))
        self.points = {}  # name -> point indices (only names with exactly one label)
        seen = Counter(names)
        for j, label in enumerate(names):
            if seen[label] == 1 and label.startswith("light '"):
                self.points[label[7:-1]] = order[bounds[j]:bounds[j + 1]]
        # The single block is a tail of one-point lights that export_lights counts as single.
        n = len(lx)
        start = n
        while start > 0:
            j = int(src[start - 1])
            label = names[j] if j < len(names) else ""
            name = label[7:-1] if label.startswith("light '") else None
            single = (name in singles) if singles is not None else (name is not None and lx.kind[start - 1] == 0)
            if not single or len(self.points.get(name, ())) != 1:
                break
            start -= 1
        self.single_start = start
        self.singles = {name for name, idx in self.points.items() if len(idx) == 1 and idx[0] >= start}
        # The sequenced lights in export order (first point of each).
        seq = [(int(idx[0]), name) for name, idx in self.points.items() if name not in self.singles]
        self.sequenced = [name for _first, name in sorted(seq)]
        self.sequenced_points = {name: len(self.points[name]) for name in self.sequenced}
        # Everything before the single block must belong to exactly-labelled sequenced lights.
        self.complete = sum(self.sequenced_points.values()) == start


def _is_single(obj):
    """Whether export_lights exports this light object as one point (point or spot without radius)."""
    light = obj.data
    return light.type in {'POINT', 'SPOT'} and light.shadow_soft_size <= 0


class SceneSync:
    """The exported scene and its versions (see the module docstring). `work` counts what each
    sync read from Blender, for the tests and the statistics."""

    def __init__(self):
        self.mesh_cache = {}
        self.settings = None
        self.versions = Counter()
        self.work = Counter()
        self.mesh = None
        self.blender_lights = None
        self.layout = None
        self.emitters = None
        #: The emitters themselves (export.emitters) of the emitter integrators (Stochastic,
        #: Reference): Blender's lights and the emissive triangles; None when not needed.
        self.light_emitters = None
        self.mesh_emitters = None
        self.world = None
        self.world_lights = None
        self.world_key = None
        self.world_job = None  # a BakeJob the viewport runs off the main thread (world_preview stand-in meanwhile)
        self._world_args = None  # what map_world needs of the world being baked (read on the main thread)
        self.visible = None
        self.error = None

    # -- full export ----------------------------------------------------------------------
    def full(self, depsgraph):
        """Export everything (the first sync, or when the incremental path cannot)."""
        scene = depsgraph.scene
        self.settings = Settings.from_scene(scene)
        self.visible = None  # the visible objects: read after the first image is on its way (`settle`)
        self._export_mesh(depsgraph, prune=False)
        self._export_lights_full(depsgraph)
        self._export_world(scene, force=True)
        self.work["full"] += 1
        for k in ("geometry", "materials", "lights", "world", "settings"):
            self.versions[k] += 1

    def settle(self, depsgraph):
        """What the incremental updates need but the first image does not (call after posting it)."""
        if self.visible is None:
            self.visible = _visible(depsgraph)

    def _export_mesh(self, depsgraph, prune=True):
        before = set(self.mesh_cache)
        self.mesh = export_meshes(depsgraph, cache=self.mesh_cache)
        self.work["mesh_exports"] += 1
        self.work["objects_read"] += len(set(self.mesh_cache) - before)
        if not prune:
            self._export_emitters()
            return
        # Drop geometry no longer in the scene (renamed, deleted, re-evaluated to new data).
        live = {(o.name_full, o.data.as_pointer() if o.data is not None else 0)
                for o in depsgraph.objects if o.type in MESH_TYPES}
        for key in [k for k in self.mesh_cache if k not in live]:
            del self.mesh_cache[key]
        self._export_emitters()

    def _export_emitters(self):
        old = self.emitters
        s = self.settings
        self.emitters = emissive_lights(self.mesh, s.emission_samples, seed=s.seed)
        self.mesh_emitters = emitters_mod.mesh_emitters(self.mesh) if s.uses_emitters else None
        self.work["emitter_exports"] += 1
        if old is None or len(old) or len(self.emitters):
            self.versions["lights"] += 1

    def _export_lights_full(self, depsgraph):
        s = self.settings
        self.blender_lights = export_lights(depsgraph, s, seed=s.seed)
        self.layout = LightLayout(self.blender_lights)
        self._export_light_emitters(depsgraph)
        self.work["light_exports_full"] += 1
        self.work["light_points_exported"] += len(self.blender_lights)
        self.versions["lights"] += 1

    def _export_light_emitters(self, depsgraph):
        # One emitter per light, read again whole (no random sequence to keep in step).
        self.light_emitters = emitters_mod.blender_lights(depsgraph) if self.settings.uses_emitters else None

    def _export_world(self, scene, force=False):
        world = scene.world
        key = (_world_fingerprint(world), self.settings.environment_lights, self.settings.environment_resolution,
               scene.frame_current)
        if not force and key == self.world_key:
            return
        self.world_key = key
        if self.world_job is not None:
            self.world_job.discard()
            self.world_job = None
        s = self.settings
        bake = None
        kind, _constant, what = world_mod.classify(world)
        if kind == 'MAP':
            res = world_mod.environment_width(world, s.environment_resolution)  # as export_world bakes it
            job = world_mod.BakeJob(world, scene.frame_current, res, res // 2)
            if not job.cached:
                # The first image cannot wait for Cycles: a stand-in now, the bake on a thread.
                self.world_job, bake = job, partial(world_preview.quick_bake, max_width=STAND_IN_WIDTH, samples=1,
                                                        look_up=False)
                self._world_args = (s.environment_lights, what, res, world.name)
        try:
            self.world, self.world_lights = world_mod.export_world(world, scene.frame_current, s.environment_lights,
                                                                   s.environment_resolution, bake=bake)
        except RuntimeError as e:
            self.world, self.world_lights = world_mod.export_world(None, scene.frame_current, 0)
            self.world.warnings.append(f"world '{world.name}': {e}")
        if bake is not None:
            what = world_preview.describe(world, scene.frame_current, s.environment_resolution, look_up=False)
            self.world.warnings[:] = [f"world '{world.name}': {what} until Cycles has baked it"]
        self.work["world_exports"] += 1
        self.versions["world"] += 1
        self.versions["lights"] += 1

    def world_from_bake(self, job):
        """(WorldExport, LightExport) of the world `job` baked, as export_world makes them from the
        cache (numpy only: the bake thread calls it, so the median cut stays off the main thread)."""
        env, patch, azimuth = job.load()
        n_lights, what, width, name = self._world_args
        return world_mod.map_world(env, patch, n_lights, what, width, name, azimuth=azimuth)

    def world_baked(self, job, result):
        """Install a finished bake's `world_from_bake`; False when the world changed meanwhile."""
        if job is not self.world_job:
            return False
        self.world_job = None
        self.world, self.world_lights = result
        self.work["world_exports"] += 1
        self.versions["world"] += 1
        self.versions["lights"] += 1
        return True

    # -- incremental ----------------------------------------------------------------------
    def update(self, depsgraph, updates=None):
        """Apply the depsgraph's updates (default: `depsgraph.updates`); returns whether anything
        the render depends on changed."""
        before = dict(self.versions)
        scene = depsgraph.scene
        c = changes(depsgraph.updates if updates is None else updates)
        settings = Settings.from_scene(scene)
        old_settings, self.settings = self.settings, settings
        if settings != old_settings:
            self.versions["settings"] += 1
        differs = lambda names: any(getattr(settings, n) != getattr(old_settings, n) for n in names)  # noqa: E731
        self.settle(depsgraph)
        if c.scene or c.membership:
            visible = _visible(depsgraph)
            c.membership |= visible != self.visible
            self.visible = visible
        if c.membership:
            self._export_mesh(depsgraph)
            self._export_lights_full(depsgraph)
            self.versions["geometry"] += 1
            self.versions["materials"] += 1
        else:
            if c.edited:
                forget_objects(self.mesh_cache, c.edited)
            if c.edited or c.moved or c.materials:
                old = self.mesh
                self._export_mesh(depsgraph)
                new = self.mesh
                same = (len(old.triangles) == len(new.triangles) and np.array_equal(old.vertices, new.vertices)
                        and np.array_equal(old.triangles, new.triangles))
                self.versions["materials" if same else "geometry"] += 1
            elif differs(EMISSION_SETTINGS):
                self._export_emitters()
            if differs(LIGHT_SETTINGS):
                self._export_lights_full(depsgraph)
            elif c.lights:
                self._export_lights_partial(depsgraph, c.lights)
        if settings.uses_emitters and (self.light_emitters is None or self.mesh_emitters is None):
            # Switched to an emitter integrator: its emitters were not exported yet.
            self._export_light_emitters(depsgraph)
            self.mesh_emitters = emitters_mod.mesh_emitters(self.mesh)
            self.versions["lights"] += 1
        if c.world or c.scene or c.materials or differs(WORLD_SETTINGS):
            self._export_world(scene)  # exports only when the world's fingerprint, settings or frame changed
        return dict(self.versions) != before

    def _export_lights_partial(self, depsgraph, names):
        """Export the changed lights again and write their points in place (see LightLayout);
        a full export when that cannot be done exactly."""
        lay = self.layout
        if lay is None or not lay.complete:
            return self._export_lights_full(depsgraph)
        objs = {}
        for name in set(names) | (set(lay.sequenced) if any(n not in lay.singles for n in names) else set()):
            ob = bpy.data.objects.get(name)
            if ob is None or ob.type != 'LIGHT' or name not in lay.points or not ob.visible_get():
                return self._export_lights_full(depsgraph)  # new, deleted, renamed, instanced or hidden
            if _is_single(ob) != (name in lay.singles):
                return self._export_lights_full(depsgraph)  # it moves between the two blocks
            objs[name] = ob.evaluated_get(depsgraph)
        redo_sequenced = any(n not in lay.singles for n in names)
        order = (lay.sequenced if redo_sequenced else []) + sorted((n for n in names if n in lay.singles),
                                                                   key=lambda n: int(lay.points[n][0]))
        fake = SimpleNamespace(scene=depsgraph.scene, object_instances=[
            SimpleNamespace(object=objs[n], matrix_world=objs[n].matrix_world, is_instance=False) for n in order])
        part = export_lights(fake, self.settings, seed=self.settings.seed)
        player = LightLayout(part, {n for n in order if n in lay.singles})
        if any(len(player.points.get(n, ())) != len(lay.points[n]) for n in order):
            return self._export_lights_full(depsgraph)  # a light now skipped, or of other point count
        old = self.blender_lights
        cols = {k: getattr(old, k).copy() for k in POINT_COLUMNS if getattr(old, k, None) is not None}
        for n in order:
            dst, src = lay.points[n], player.points[n]
            for k, a in cols.items():
                a[dst] = getattr(part, k)[src]
        self.blender_lights = replace(old, **cols)
        self._export_light_emitters(depsgraph)
        self.work["light_exports_partial"] += 1
        self.work["light_points_exported"] += len(part)
        self.versions["lights"] += 1

    # -- for the render thread ------------------------------------------------------------
    def snapshot(self, film_transparent=None):
        lights = lights_mod.concatenate([self.blender_lights, self.emitters, self.world_lights])
        s = self.settings
        warnings = list(self.mesh.warnings) + list(lights.warnings) + list(self.world.warnings)
        emitters = None
        if s.uses_emitters:
            emitters = emitters_mod.concatenate([self.light_emitters, self.mesh_emitters,
                                                 emitters_mod.world_emitters(self.world)])
            warnings += list(emitters.warnings)
        scene = SceneArrays(mesh=self.mesh, lights=lights, world=self.world, emitters=emitters,
                            film_transparent=s.film_transparent, warnings=warnings)
        v = self.versions
        return Snapshot(scene, s, v["geometry"], v["materials"], v["lights"], v["world"], v["settings"], self.error)
