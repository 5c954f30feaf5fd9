"""The one loop that drives the core's wavefront integrators to completion with Embree
visibility (the protocol is core/src/wavefront.rs: `next_rays` hands out a batch of shadow
rays, `set_visibility` takes one flag per ray).

Integrators alternate: while Embree traces one integrator's batch (on the tracer's thread
pool, dispatched from a helper thread), the core builds the next integrator's batch. Both
release the GIL. An integrator's result depends only on its own rays, so the output is the
same whatever the timing and the batch sizes."""
import time

import numpy as np


class Cancelled(Exception):
    """The user pressed Esc (the driver polls after every batch)."""


class Driver:
    """Traces shadow rays for integrators; counts rays, batches and the time of both sides
    into `counters` (stats.Counters)."""

    def __init__(self, tracer, dispatch, counters, rays_per_batch):
        self.tracer = tracer
        self.dispatch = dispatch  # a one-thread executor: hands batches to the tracer's pool
        self.counters = counters
        self.rays_per_batch = int(rays_per_batch)
        #: None: visibility is `tracer`'s occlusion (bool); else a function of (origins,
        #: directions, tfar) giving float32 transmittances (see-through shadow casters).
        self.visibility = None

    def _trace(self, batch):
        t0 = time.perf_counter()
        o, d, tf = batch
        vis = ~self.tracer.occluded(o, d, tf) if self.visibility is None else self.visibility(o, d, tf)
        self.counters.trace_seconds += time.perf_counter() - t0
        return vis

    def run(self, integrators, should_stop=lambda: False, on_progress=lambda f: None):
        """Run `integrators` (two at a time, alternating) until every one is finished.
        Raises Cancelled when `should_stop()` turns true."""
        c = self.counters
        budget = max(1, self.rays_per_batch // max(1, min(2, len(integrators))))
        inflight = {}

        def launch(i):
            t0 = time.perf_counter()
            batch = integrators[i].next_rays(budget)
            c.core_seconds += time.perf_counter() - t0
            if batch is not None:
                inflight[i] = (self.dispatch.submit(self._trace, batch), len(batch[2]))

        for i in range(len(integrators)):
            launch(i)
        while inflight:
            for i in sorted(inflight):
                fut, k = inflight.pop(i)
                vis = fut.result()
                t0 = time.perf_counter()
                integrators[i].set_visibility(vis)
                c.core_seconds += time.perf_counter() - t0
                c.shadow_rays += k
                c.batches += 1
                launch(i)
            on_progress(float(np.mean([g.progress() for g in integrators])))
            if should_stop():
                for fut, _ in inflight.values():
                    fut.result()  # let Embree finish the batches in flight before unwinding
                raise Cancelled()
