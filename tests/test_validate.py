"""The real-scene suite's own machinery (validate/): SOURCE files, asset extraction from a
repository snapshot with checksums, and the figures of the report on synthetic images whose
answers are known. (The suite itself, `make validate`, is not part of the tests.)"""
import pathlib
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "validate"))

import fetch_assets  # noqa: E402
import run  # noqa: E402
import sources  # noqa: E402


def _git(cwd, *args):
    subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True)


@pytest.fixture
def snapshot(tmp_path, monkeypatch):
    """A bare repository like the tool library's snapshots (mirror/<owner>+<name>/repo) with
    one file and one folder, and a scene folder whose SOURCE names them."""
    work = tmp_path / "work"
    (work / "models").mkdir(parents=True)
    (work / "scene.txt").write_bytes(b"scene description\n")
    (work / "models" / "a.obj").write_bytes(b"v 0 0 0\n")
    (work / "models" / "b.obj").write_bytes(b"v 1 0 0\n")
    _git(work, "init", "-q")
    _git(work, "add", ".")
    _git(work, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "assets")
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=work, capture_output=True, text=True).stdout.strip()
    mirror = tmp_path / "mirror"
    subprocess.run(["git", "clone", "-q", "--bare", str(work), str(mirror / "someone+assets" / "repo")], check=True)
    scenes = tmp_path / "scenes"
    (scenes / "demo").mkdir(parents=True)
    (scenes / "demo" / "import_scene.py").write_text("")
    monkeypatch.setattr(sources, "SCENES", scenes)
    monkeypatch.setenv("LC_MIRROR", str(mirror))
    monkeypatch.setenv("LC_CACHE", str(tmp_path / "cache"))
    folder = sources.folder_digest([("a.obj", sources.sha256_bytes(b"v 0 0 0\n")),
                                    ("b.obj", sources.sha256_bytes(b"v 1 0 0\n"))])
    text = (f"# demo\nrepository: someone/assets\ncommit: {commit}\nlicence: CC0\nchanges: none\nfiles:\n"
            f"  {sources.sha256_bytes(b'scene description' + bytes([10]))}  scene.txt\n  {folder}  models/\n")
    (scenes / "demo" / "SOURCE").write_text(text)
    return scenes / "demo" / "SOURCE", commit, mirror


def test_source_file_is_parsed(snapshot):
    src = sources.read_source("demo")
    assert src.repository == "someone/assets" and src.get("licence") == "CC0"
    assert [e.path for e in src.files] == ["scene.txt", "models/"] and src.files[1].is_folder


def test_extract_writes_and_verifies_every_file(snapshot):
    out = fetch_assets.extract(sources.read_source("demo"), verbose=False)
    assert (out / "scene.txt").read_bytes() == b"scene description\n"
    assert (out / "models" / "b.obj").read_bytes() == b"v 1 0 0\n"
    assert fetch_assets.checksum_lines("demo", ["scene.txt", "models/"]) == \
        [line for line in snapshot[0].read_text().splitlines() if line.startswith("  ")]


def test_a_wrong_checksum_stops_extraction(snapshot):
    path = snapshot[0]
    path.write_text(path.read_text().replace(sources.read_source("demo").files[0].sha256, "0" * 64))
    with pytest.raises(fetch_assets.MissingAsset, match="checksum of scene.txt"):
        fetch_assets.extract(sources.read_source("demo"), verbose=False)


def test_a_missing_snapshot_says_what_to_fetch(snapshot, monkeypatch, tmp_path):
    monkeypatch.setenv("LC_MIRROR", str(tmp_path / "elsewhere"))
    with pytest.raises(fetch_assets.MissingAsset, match=r"github:someone/assets.*commit [0-9a-f]{40}"):
        fetch_assets.extract(sources.read_source("demo"), verbose=False)


def test_a_missing_commit_is_named(snapshot):
    path, commit, _ = snapshot
    path.write_text(path.read_text().replace(commit, "1" * 40))
    with pytest.raises(fetch_assets.MissingAsset, match="lacks commit 1111"):
        fetch_assets.extract(sources.read_source("demo"), verbose=False)


def test_every_suite_scene_has_a_complete_source():
    names = sources.scene_names()
    assert len(names) >= 5
    for name in names:
        src = sources.read_source(name)
        assert len(src.commit) == 40 and src.get("changes") and src.get("kind"), name


def test_box_filter_equals_brute_force():
    rng = np.random.default_rng(1)
    img = rng.random((9, 13))
    got = run.box_filter(img, radius=2)
    for y in range(9):
        for x in range(13):
            win = img[max(0, y - 2):y + 3, max(0, x - 2):x + 3]
            assert got[y, x] == pytest.approx(win.mean(), rel=1e-9)


def test_cycles_noise_is_recovered_from_two_seeds():
    """c_N and c_M: truth plus independent noise of variance s^2/N and s^2/M."""
    rng = np.random.default_rng(2)
    truth = np.full((200, 300, 3), 0.5)
    s2, n, m = 4.0, 1024, 256
    c_n = truth + rng.normal(0, np.sqrt(s2 / n), truth.shape)
    c_m = truth + rng.normal(0, np.sqrt(s2 / m), truth.shape)
    var_n, sigma = run.cycles_noise(c_n, c_m, n, m)
    assert var_n == pytest.approx(s2 / n, rel=0.02)
    # Per pixel, the channel mean's deviation: variance s^2 / (3 N).
    assert float(np.median(sigma)) == pytest.approx(np.sqrt(s2 / (3 * n)), rel=0.1)


def test_figures_of_a_known_image():
    """An image equal to the reference except a block 3x brighter: mean ratio, the fraction of
    pixels more than 2x off, and the noise-corrected RMSE (here without noise) are exact."""
    ref = np.full((100, 100, 3), 0.2)
    img = ref.copy()
    img[:10, :20] *= 3.0
    fig = run.image_figures(img, ref, 0.0, np.zeros((100, 100)))
    assert fig["mean_ratio"] == pytest.approx(1.0 + 2.0 * 200 / 10000)
    assert fig["off2x_fraction"] == pytest.approx(200 / 10000)
    assert fig["brighter_2x_fraction"] == pytest.approx(200 / 10000)
    assert fig["rel_rmse"] == pytest.approx(np.sqrt(200 / 10000 * 0.4 ** 2) / 0.2)
    assert fig["rel_rmse_corrected"] == pytest.approx(fig["rel_rmse"])
    # Pixels whose reference is too noisy are not judged.
    sigma = np.zeros((100, 100))
    sigma[:10, :10] = 1.0
    fig = run.image_figures(img, ref, 0.0, sigma)
    assert fig["judged_fraction"] == pytest.approx(0.99)
    assert fig["off2x_fraction"] == pytest.approx(100 / 9900)


def test_a_light_leak_into_black_counts_as_off():
    """Cycles black where the image is lit (a leak): off, through the dark floor, not 0/0."""
    ref = np.full((50, 50, 3), 0.1)
    ref[:, :25] = 0.0
    img = np.full((50, 50, 3), 0.1)
    fig = run.image_figures(img, ref, 0.0, np.zeros((50, 50)))
    assert fig["off2x_fraction"] == pytest.approx(0.5) and fig["brighter_2x_fraction"] == pytest.approx(0.5)


def _fig(mean_ratio, rel_rmse, seconds):
    f = {"mean_ratio": mean_ratio, "rel_rmse": rel_rmse, "rel_rmse_corrected": rel_rmse, "off2x_fraction": 0.0,
         "brighter_2x_fraction": 0.0, "judged_fraction": 1.0, "seconds": seconds, "point_lights": 10,
         "shadow_rays_per_pixel": 3.0, "warnings": [], "simulated": {}}
    f["mean_ok"], f["rmse_ok"] = run.targets_met(f, 0.01)
    return f


def test_each_engine_is_judged_against_its_own_truth(tmp_path):
    """1-sample renders against point-filtered Cycles, the defaults against the 1-pixel box: the
    table shows both targets, the CSV gives each engine's row the noise and filter of its truth,
    and the images difference each engine against its own truth."""
    assert run.TRUTH == {"reference": "point", "lightcuts": "point", "default": "box"}
    cy = {"samples": 1024, "noise_rel": 0.004, "seconds": 10.0, "cached": False, "noise_seconds": 3.0,
          "noise_cached": False}
    r = {"scene": "demo", "kind": "a test", "triangles": 12, "resolution": [8, 6], "errors": [],
         "source": {"repository": "a/b", "commit": "0" * 40, "licence": "CC0"},
         "cycles": dict(cy, filter="point"), "cycles_box": dict(cy, noise_rel=0.003, filter="box"),
         "reference": _fig(1.002, 0.01, 1.0), "lightcuts": _fig(0.99, 0.03, 0.5), "default": _fig(1.05, 0.2, 9.0)}
    row = run.table_row(r)
    assert len(row) == len(run.HEADER)
    assert row[run.HEADER.index("targets REF / DEF")] == "met / **not met**"
    assert "0.4% / 0.3%" in row[run.HEADER.index("Cycles spp (noise point / box)")]
    assert row[run.HEADER.index("DEF mean ratio")] == "1.050 **x**"
    run.write_csv([r], tmp_path / "r.csv")
    import csv
    rows = {x["engine"]: x for x in csv.DictReader(open(tmp_path / "r.csv"))}
    assert set(rows) == {"reference", "lightcuts", "default"}
    assert rows["default"]["cycles_filter"] == "box" and float(rows["default"]["cycles_noise_rel"]) == 0.003
    assert rows["reference"]["cycles_filter"] == "point" and float(rows["reference"]["cycles_noise_rel"]) == 0.004
    failed = run.table_row({"scene": "x", "errors": ["import: broken"]})
    assert len(failed) == len(run.HEADER) and failed[-1] == "failed: import: broken"
    # The difference images: an engine equal to its own truth is black there.
    point, box = np.full((6, 8, 3), 0.5), np.full((6, 8, 3), 0.25)
    run.write_images(tmp_path, {"point": point, "box": box}, {"reference": point, "default": box})
    assert (tmp_path / "side_by_side.png").exists()
    Image = pytest.importorskip("PIL.Image")
    diff = np.asarray(Image.open(tmp_path / "difference_x4.png").convert("RGB"))[14:]  # below the labels
    assert diff.shape[1] == 8 + 4 + 8  # two panels and the gap
    assert diff[:, :8].max() == 0 and diff[:, 12:].max() == 0  # each against its own truth: no difference


def test_engines_are_asked_for_direct_light_as_cycles_is(addon, tmp_path):
    """The imported scenes keep Blender's default Light Paths (12 bounces, 4 diffuse), which
    Lightcuts simulates as VPLs: the suite's engine renders must ask for direct light, as its
    Cycles truth does (until 2026-12-24 they did not: hyperion_hdri's glass ball gathered glossy
    VPL light 30x its direct light)."""
    import bpy
    import scenes
    sc = scenes.plane_scene((16, 12))
    scenes.add_light('POINT', (0.0, 0.0, 3.0), 500.0)
    sc.cycles.max_bounces, sc.cycles.diffuse_bounces = 12, 4
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True)
    for engine in ("reference", "default"):
        info, err = run.render(blend, engine, tmp_path / f"{engine}.exr", tmp_path / f"{engine}.json")
        assert err is None, err
        assert info["indirect_bounces"] == 0 and info["vpls"] == 0, (engine, info["simulated"])
