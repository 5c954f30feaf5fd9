"""What a render did, as declared data: the counters the pipeline accumulates while it works,
and the `RenderStats` of a finished render that the engine prints, stores in the EXR's
metadata and keeps in `engine.LAST_STATS` (its `as_dict()`)."""
from dataclasses import asdict, dataclass, field


@dataclass
class ReconstructionCounters:
    """Node decisions of the reconstruction cuts and the corner samples they used."""
    interpolated: int = 0
    discarded: int = 0
    recursed: int = 0
    shadow_rayed: int = 0
    own_lightcut: int = 0  # eye samples with too few compatible corners (their own lightcut)
    corners: int = 0
    blocks: int = 0
    corner_rays: int = 0

    def add(self, other):
        for k, v in asdict(other).items():
            setattr(self, k, getattr(self, k) + v)

    def summary(self, shadow_rays, npix, spp):
        """Fractions of the node decisions, per-pixel and per-eye-ray counts (stats and README)."""
        nodes = max(self.interpolated + self.discarded + self.recursed + self.shadow_rayed, 1)
        eye = max(npix * spp, 1)
        return {
            "interpolated": self.interpolated / nodes, "discarded": self.discarded / nodes,
            "recursed": self.recursed / nodes, "shadow_rayed": self.shadow_rayed / nodes,
            "own_lightcut_eye_rays": self.own_lightcut / eye,
            "corners": self.corners, "blocks": self.blocks, "corner_shadow_rays": self.corner_rays,
            "eye_rays_per_pixel": spp, "corner_eye_rays_per_pixel": self.corners / max(npix, 1),
            "shadow_rays_per_eye_ray": (shadow_rays - self.corner_rays) / eye,
            "shadow_rays_per_pixel": shadow_rays / max(npix, 1),
        }


@dataclass
class Counters:
    """Accumulated by the pipeline over a render (every tile)."""
    shadow_rays: int = 0
    eye_rays: int = 0
    trace_seconds: float = 0.0  # Embree, shadow and eye rays
    core_seconds: float = 0.0  # the Rust core's next_rays / set_visibility
    batches: int = 0
    build_seconds: float = 0.0  # tracers, VPLs, light trees
    tree_seconds: float = 0.0
    tree_nodes: int = 0
    tree_bytes_per_light: float = 0.0
    vpls: int = 0
    vpl_paths: int = 0
    vpl_rays: int = 0
    vpl_seconds: float = 0.0
    reconstruction: ReconstructionCounters = field(default_factory=ReconstructionCounters)


@dataclass
class RenderStats:
    """A finished (or cancelled) render."""
    integrator: str
    resolution: list
    region: list
    samples_per_pixel: int
    threads: int
    point_lights: int
    lights_by_type: dict
    triangles: int
    indirect_bounces: int
    vpl_clamp_distance: float
    vpl_glossy_clamp: float
    error_ratio: float
    max_cut_size: int
    export_seconds: float
    render_seconds: float
    tiles_done: int
    tiles: int
    cancelled: bool
    warnings: list
    simulated: dict
    world: dict
    counters: Counters
    #: Emitters the emitter integrators sample (lights, triangle sides, world regions, VPLs); 0 otherwise.
    emitters: int = 0
    reconstruction: dict = None

    def as_dict(self):
        """Flat JSON-able dict (the counters' fields at the top level, as the EXR metadata and
        `engine.LAST_STATS` hold them)."""
        d = asdict(self)
        c = d.pop("counters")
        c.pop("reconstruction")
        npix = max(self.region[2] * self.region[3], 1)
        d.update(
            vpls=c["vpls"], vpl_paths=c["vpl_paths"], vpl_rays=c["vpl_rays"], vpl_seconds=c["vpl_seconds"],
            setup_seconds=c["build_seconds"], tree_seconds=c["tree_seconds"], tree_nodes=c["tree_nodes"],
            tree_bytes_per_light=c["tree_bytes_per_light"], shadow_rays=c["shadow_rays"],
            shadow_rays_per_pixel=c["shadow_rays"] / npix, trace_seconds=c["trace_seconds"],
            core_seconds=c["core_seconds"], eye_rays=c["eye_rays"], batches=c["batches"],
            shadow_rays_per_second=c["shadow_rays"] / max(c["trace_seconds"], 1e-9))
        if d["reconstruction"] is None:
            del d["reconstruction"]
        return d
