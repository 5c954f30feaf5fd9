"""The render settings, once: what `scene.lightcuts` (and Blender's own settings the engine
honours) mean for a render, as one frozen object with no bpy inside.

`Settings.from_scene(scene)` is the only place that reads the scene's settings; every default
is written here once (`properties.py` takes its defaults from `DEFAULTS`); the core's keyword
arguments come from here too (`lightcut_args`, `shading_params`)."""
import math
from dataclasses import dataclass, field, fields, replace

#: Cycles' default Light Paths > Transparent max bounces (when the Cycles add-on is not there).
DEFAULT_TRANSPARENT_BOUNCES = 8


@dataclass(frozen=True)
class ReconstructionSettings:
    """Thresholds of the reconstruction cuts (README, "Reconstruction cuts", explains the defaults)."""
    similarity: float = 0.25  # interpolate when corner impostor intensities are within 1 + this
    glossy_coherence: float = 0.995  # glossy points interpolate impostors with |mean direction| >= this
    normal_angle: float = 30.0  # degrees: split blocks whose normals differ more
    depth_ratio: float = 0.02  # split blocks whose points leave each other's tangent plane by this x distance
    shadow_difference: float = 0.1  # split blocks whose corners' visible fractions differ more
    min_corners: int = 4  # fewer compatible corners than this: the sample gets its own lightcut
    verify_fraction: float = 0.1  # interpolated clusters above this share of the estimate get a shadow ray


@dataclass(frozen=True)
class Settings:
    """Everything a render's pipeline needs from the scene (plain values)."""
    #: 'STOCHASTIC' (stochastic lightcuts over the emitters), 'REFERENCE' (every emitter),
    #: 'LIGHTCUTS' and 'RECONSTRUCTION' (the 2005 method over point lights), 'POINTS_REFERENCE'
    #: (every point light: the 2005 method's ground truth).
    integrator: str = "STOCHASTIC"
    #: A cluster's error bound must stay below this fraction of the point's estimate (Weber's law, 2%).
    error_ratio: float = 0.02
    max_cut_size: int = 1000
    #: Eye rays per pixel (the most, with adaptive sampling). The defaults (128, adaptive at 5%,
    #: 16 first) bring every sample scene to about 3% relative RMSE of converged Cycles
    #: (README, bench/convergence.py); one sample of Stochastic is about 50%.
    samples: int = 128
    #: Adaptive sampling: pixels get samples until their estimated relative error (LC Error) is
    #: below this; 0 = every pixel gets `samples`.
    adaptive_threshold: float = 0.05
    adaptive_min_samples: int = 16
    #: REFERENCE: points per emitter per eye sample (delta lights one).
    reference_samples: int = 1
    #: STOCHASTIC and REFERENCE: glossy points also sample their lobe, combined with the light
    #: samples by multiple importance sampling (sharp reflections of lights and of the world).
    bsdf_sampling: bool = True
    area_light_samples: int = 64  # oriented point lights per area light
    soft_light_samples: int = 16  # points per point/spot light with a radius, directions per sun with an angle
    emission_samples: int = 1024  # oriented point lights for all emissive meshes together
    environment_lights: int = 256  # directional lights of a non-black world (a power of two)
    environment_resolution: int = 1024  # width of the map Cycles evaluates a non-constant world into
    #: Indirect light at all (Render > Lightcuts > Indirect's header checkbox).
    use_indirect: bool = True
    #: The bounce count from the scene's Light Paths (as Cycles renders it), else `indirect_bounces`.
    use_cycles_bounces: bool = True
    #: Diffuse bounces of indirect light (instant radiosity); 0 = none, no VPLs at all. In a
    #: render's Settings, the count in effect; in DEFAULTS, the engine's own count.
    indirect_bounces: int = 0
    #: Where `indirect_bounces` came from ("Cycles light paths", "engine setting" or "switched off").
    bounce_source: str = "engine setting"
    vpl_count: int = 10000  # VPLs to aim for (photon paths = vpl_count / indirect_bounces)
    #: VPL 1/d^2 clamp distance, scene units (core ShadingParams::vpl_min_distance).
    vpl_clamp_distance: float = 0.1
    #: VPL glossy clamp, in multiples of a white diffuse surface's material term 1/pi; values
    #: below 1 count as 1, 0 = off (core ShadingParams::vpl_max_material).
    vpl_glossy_clamp: float = 16.0
    pixel_filter: str = "BOX"  # 'BOX' | 'BLACKMAN_HARRIS'
    filter_width: float = 1.5  # pixels (Blackman-Harris)
    reconstruction: ReconstructionSettings = field(default_factory=ReconstructionSettings)
    seed: int = 0
    tile_size: int = 64
    #: Threads for Embree and the core; 0 = all cores. From Blender's Performance > Threads
    #: (which `blender -t N` sets), as Cycles does.
    threads: int = 0
    film_transparent: bool = False
    #: See-through surfaces an eye or shadow ray passes at most: Cycles' Light Paths > Transparent.
    transparent_max_bounces: int = 8
    rays_per_batch: int = 1 << 20  # shadow rays handed to Embree at once

    @staticmethod
    def from_scene(scene):
        """The settings of `scene` (its `scene.lightcuts`, Cycles' light paths when asked and
        its transparent bounces, Film > Transparent and Performance > Threads)."""
        s = scene.lightcuts
        bounces, source = scene_bounces(scene)
        # `render.threads` is the effective count: the fixed number, or in Auto the machine's (or
        # `blender -t N`'s) count.
        threads = max(1, int(scene.render.threads))
        recon = {f.name: getattr(s, "recon_" + f.name) for f in fields(ReconstructionSettings)}
        recon["normal_angle"] = normal_angle_degrees(recon["normal_angle"])
        recon = ReconstructionSettings(**recon)
        copied = {f.name: getattr(s, f.name) for f in fields(Settings)
                  if f.name not in {"indirect_bounces", "bounce_source", "reconstruction", "threads",
                                    "film_transparent", "rays_per_batch", "transparent_max_bounces"}}
        cycles = getattr(scene, "cycles", None)
        transparent = int(getattr(cycles, "transparent_max_bounces", DEFAULT_TRANSPARENT_BOUNCES))
        return Settings(**copied, indirect_bounces=bounces, bounce_source=source, reconstruction=recon,
                        threads=threads, film_transparent=bool(scene.render.film_transparent),
                        transparent_max_bounces=max(0, transparent))

    def with_(self, **changes):
        return replace(self, **changes)

    @property
    def spp(self):
        return max(1, int(self.samples))

    @property
    def uses_tree(self):
        """A light tree is built (every integrator but the references)."""
        return self.integrator in ("LIGHTCUTS", "RECONSTRUCTION", "STOCHASTIC")

    @property
    def uses_emitters(self):
        """The emitters themselves (stochastic lightcuts and the emitter reference), not points."""
        return self.integrator in ("STOCHASTIC", "REFERENCE")

    @property
    def adaptive(self):
        return self.adaptive_threshold > 0.0 and self.spp > 1

    #: Loosest per-sample error ratio of the stochastic cut (a cut of the roots alone is still drawn
    #: by importance: unbiased, only noisier).
    MAX_SAMPLE_ERROR_RATIO = 0.5

    @property
    def sample_error_ratio(self):
        """The error ratio each eye sample's stochastic cut is chosen under. The estimate of a
        cut is unbiased and its relative noise is of the order of the ratio, so the mean of a
        pixel's n samples is within error_ratio when each sample's cut is within error_ratio x
        sqrt(n): n is the samples every pixel gets (adaptive_min_samples with adaptive sampling,
        which adds samples where the estimate says the pixel is not there yet)."""
        n = min(self.spp, max(1, int(self.adaptive_min_samples))) if self.adaptive else self.spp
        return min(self.MAX_SAMPLE_ERROR_RATIO, float(self.error_ratio) * math.sqrt(n))

    def lightcut_args(self):
        """Keyword arguments of the core's lightcut-based integrators."""
        return dict(error_ratio=float(self.error_ratio), max_cut_size=int(self.max_cut_size), threads=self.threads)

    def vpl_glossy_clamp_term(self):
        """The core's `vpl_glossy_clamp` (largest material term, 1/sr; 0 = off) from the setting
        in multiples of a white diffuse surface's 1/pi (values below 1 count as 1)."""
        f = float(self.vpl_glossy_clamp)
        return 0.0 if f <= 0.0 else max(f, 1.0) / math.pi

    def shading_params(self, core, min_distance, ray_epsilon, far):
        """The core's ShadingParams for a scene of this scale."""
        return core.ShadingParams(min_distance=min_distance, ray_epsilon=ray_epsilon, far=far,
                                  vpl_clamp_distance=float(self.vpl_clamp_distance),
                                  vpl_glossy_clamp=self.vpl_glossy_clamp_term())


def scene_bounces(scene):
    """(indirect bounces, where the count came from) for `scene`: by default its Light Paths
    (min of Max Bounces and Diffuse, what Cycles renders of diffuse interreflection), the
    engine's own count when *From Light Paths* is off (or the Cycles add-on is not there), 0
    when Indirect is switched off."""
    s = scene.lightcuts
    if not s.use_indirect:
        return 0, "switched off"
    cy = getattr(scene, "cycles", None)
    if s.use_cycles_bounces and cy is not None and hasattr(cy, "diffuse_bounces"):
        return max(0, min(int(cy.max_bounces), int(cy.diffuse_bounces))), "Cycles light paths"
    return max(0, int(s.indirect_bounces)), "engine setting"


def normal_angle_degrees(radians):
    """The reconstruction normal angle in degrees from the ANGLE property (float32 radians).
    Rounded to 1e-4 degree: that recovers the value typed (30 stays exactly 30, as the
    thresholds were before the property held radians). A value above pi can only be degrees
    stored by a version whose property held degrees."""
    r = float(radians)
    return round(r if r > math.pi else math.degrees(r), 4)


#: The defaults, for properties.py and everything else that needs one.
DEFAULTS = Settings()
