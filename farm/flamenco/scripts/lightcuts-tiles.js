// SPDX-License-Identifier: GPL-3.0-or-later
//
// Flamenco job type `lightcuts-tiles`: one still split over the farm. Each tile is a task that
// renders a render border with crop; a last task, after all tiles, merges them into the full
// multilayer EXR with farm/flamenco/merge_tiles.py, run by the Worker's Blender.
//
// Install: copy this file into the `scripts/` folder next to the flamenco-manager executable
// (the job type is named after the file) and merge_tiles.py to the shared storage; set its path
// in the Manager variable `lightcuts_merge` (or pass `merge_script` with the job).
//
// Tiles follow the engine's tile grid (its tile side from the image's bottom-left corner): the
// Reconstruction integrator lays out its 4x4 blocks and corner samples per engine tile, so a
// border that cuts an engine tile in two would render other pixels there than the single-machine
// render does. Along the grid every integrator gives the same pixels (tests/test_border_tiles.py).

const JOB_TYPE = {
    label: "Lightcuts Tiled Still",
    description: "Render one frame as render-border tiles, one task each, then merge them into one multilayer EXR",
    settings: [
        { key: "frame", type: "int32", required: true, eval: "C.scene.frame_current",
          description: "Frame to render" },
        { key: "tiles_x", type: "int32", default: 2, propargs: {min: 1, max: 64},
          description: "Tiles across (rounded to the engine's tile grid)" },
        { key: "tiles_y", type: "int32", default: 2, propargs: {min: 1, max: 64},
          description: "Tiles down (rounded to the engine's tile grid)" },
        { key: "tile_size", type: "int32", required: true, eval: "C.scene.lightcuts.tile_size", visible: "hidden",
          description: "The engine's tile size setting in pixels" },
        { key: "samples", type: "int32", required: true, eval: "C.scene.lightcuts.samples", visible: "hidden",
          description: "Samples per pixel: the engine shrinks its tiles at high sample counts" },
        { key: "resolution_x", type: "int32", required: true, visible: "hidden",
          eval: "C.scene.render.resolution_x * C.scene.render.resolution_percentage // 100",
          description: "Image width in pixels (resolution x percentage)" },
        { key: "resolution_y", type: "int32", required: true, visible: "hidden",
          eval: "C.scene.render.resolution_y * C.scene.render.resolution_percentage // 100",
          description: "Image height in pixels (resolution x percentage)" },
        { key: "render_output_path", type: "string", subtype: "file_path", required: true,
          description: "Directory and file name stem of the merged image; tiles go to a 'tiles' folder beside it" },
        { key: "merge_script", type: "string", subtype: "file_path", default: "{lightcuts_merge}", visible: "submission",
          description: "Path of merge_tiles.py as the Workers see it" },
        { key: "blendfile", type: "string", required: true, description: "Path of the Blend file to render", visible: "web" },
        { key: "scene", type: "string", required: true, eval: "C.scene.name", visible: "web",
          description: "Name of the scene to render" },
    ]
};

// As simple-blender-render: a re-queued task does not overwrite a finished image.
const py_render_settings = [
    "import bpy",
    "r = bpy.context.scene.render",
    "r.use_file_extension = True",
    "r.use_overwrite = False",
    "r.use_placeholder = False",
];

function compileJob(job) {
    const s = job.settings;
    const width = s.resolution_x, height = s.resolution_y;
    if (!(width > 0 && height > 0)) throw `resolution ${width}x${height} is not a valid image size`;
    if (!(s.tile_size > 0)) throw `tile_size ${s.tile_size} must be positive`;
    const grid = engineTileSide(s.tile_size, s.samples || 1);

    const xs = gridEdges(width, s.tiles_x || 1, grid);
    const ys = gridEdges(height, s.tiles_y || 1, grid);
    const out = s.render_output_path;
    const outDir = path.dirname(out);
    const stem = path.basename(out);
    const tileDir = path.join(outDir, "tiles");
    const frame = `${s.frame}`;
    const framePadded = frame.padStart(6, "0");

    const merge = author.Task("merge", "blender");
    const mergeArgs = ["--python-exit-code", "1", "--python", s.merge_script || "{lightcuts_merge}", "--",
                       "--output", path.join(outDir, `${stem}_${framePadded}.exr`),
                       "--size", `${width}`, `${height}`];
    let n = 0;
    for (let j = 0; j + 1 < ys.length; j++) {
        for (let i = 0; i + 1 < xs.length; i++) {
            const x0 = xs[i], x1 = xs[i + 1], y0 = ys[j], y1 = ys[j + 1];
            const name = `tile-${pad2(n)}`;
            const task = author.Task(`${name} x${x0}-${x1} y${y0}-${y1}`, "blender");
            task.addCommand(author.Command("blender-render", {
                exe: "{blender}",
                exeArgs: "{blenderArgs}",
                argsBefore: [],
                blendfile: s.blendfile,
                args: ["--scene", s.scene,
                       "--python-expr", py_render_settings.concat(borderSettings(x0, y0, x1, y1, width, height)).join("; "),
                       "--render-output", path.join(tileDir, `${name}_######`),
                       "--render-format", "OPEN_EXR_MULTILAYER",
                       "--render-frame", frame],
            }, 1));
            job.addTask(task);
            merge.addDependency(task);
            mergeArgs.push("--tile", path.join(tileDir, `${name}_${framePadded}.exr`),
                           `${x0}`, `${y0}`, `${x1 - x0}`, `${y1 - y0}`);
            n++;
        }
    }
    merge.addCommand(author.Command("blender-render", {
        exe: "{blender}",
        exeArgs: "{blenderArgs}",
        argsBefore: [],
        blendfile: "",  // no file: the script does the work
        args: mergeArgs,
    }, 1));
    job.addTask(merge);
    print(`lightcuts-tiles: ${n} tiles of ${width}x${height} on a ${grid}-pixel grid, then a merge`);
}

// The engine's tile side: lightcuts_addon/engine.py tile_side() (tiles hold at most
// MAX_SAMPLES_PER_TILE eye samples). make test-farm renders a still where it is below tile_size.
const MAX_SAMPLES_PER_TILE = 1 << 16;
function engineTileSide(tileSize, spp) {
    return Math.max(1, Math.min(tileSize, Math.floor(Math.sqrt(Math.floor(MAX_SAMPLES_PER_TILE / Math.max(1, spp))))));
}

// `count` spans over [0, size] with edges rounded to multiples of `grid` (empty spans dropped).
function gridEdges(size, count, grid) {
    const edges = [0];
    for (let k = 1; k < count; k++) {
        const e = Math.min(size, Math.round(k * size / count / grid) * grid);
        if (e > edges[edges.length - 1] && e < size) edges.push(e);
    }
    edges.push(size);
    return edges;
}

// Render border of the pixels [x0, x1) x [y0, y1) (from the bottom left), cropped. Blender takes
// int(fraction * size) as the first and last pixel, so the fractions sit half a pixel inside.
function borderSettings(x0, y0, x1, y1, width, height) {
    const f = (v, size) => (v >= size ? "1.0" : `${(v + 0.5) / size}`);
    return [
        "r.use_border = True",
        "r.use_crop_to_border = True",
        `r.border_min_x = ${f(x0, width)}`,
        `r.border_max_x = ${f(x1, width)}`,
        `r.border_min_y = ${f(y0, height)}`,
        `r.border_max_y = ${f(y1, height)}`,
    ];
}

function pad2(n) {
    return `${n}`.padStart(2, "0");
}
