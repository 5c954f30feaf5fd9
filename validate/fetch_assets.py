"""Fill the asset cache of the validation scenes from local repository snapshots.

For every scene under validate/scenes/ (or the ones named), read its SOURCE (repository,
commit, files with checksums), take each file at that commit out of the snapshot the tool
library's `fetch` made (/work/.mirror/<owner>+<name>/repo, a bare git directory; LC_MIRROR
overrides /work/.mirror), check its sha256 and write it to $LC_CACHE/validate/<scene>/src/
at its repository path. Nothing is downloaded here: a missing snapshot, commit or file is
reported with what to fetch, and the step fails.

    python validate/fetch_assets.py [SCENE ...]
    python validate/fetch_assets.py --checksums SCENE PATH [PATH ...]   # lines for a SOURCE file
"""
import argparse
import pathlib
import subprocess
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import sources  # noqa: E402


class MissingAsset(Exception):
    pass


def git_dir(repository):
    owner, name = repository.split("/", 1)
    return sources.mirror_root() / f"{owner}+{name}" / "repo"


def _git(gdir, *args, input_bytes=None):
    r = subprocess.run(["git", f"--git-dir={gdir}", *args], input=input_bytes, capture_output=True)
    if r.returncode != 0:
        raise MissingAsset(r.stderr.decode(errors="replace").strip() or f"git {' '.join(args)} failed")
    return r.stdout


def _fetch_hint(src):
    return (f"bring github:{src.repository} onto this machine with the tool library's `fetch` "
            f"(it needs commit {src.commit}), then run `make validate` again")


def _check_snapshot(src):
    gdir = git_dir(src.repository)
    if not (gdir / "HEAD").exists():
        raise MissingAsset(f"scene '{src.name}': no snapshot of {src.repository} at {gdir}: {_fetch_hint(src)}")
    try:
        _git(gdir, "cat-file", "-e", f"{src.commit}^{{commit}}")
    except MissingAsset:
        raise MissingAsset(f"scene '{src.name}': the snapshot at {gdir} lacks commit {src.commit}: "
                           f"{_fetch_hint(src)}") from None
    return gdir


def _blobs(gdir, commit, path):
    """[(path in repo, blob id)] of a file or of every file under a folder at `commit`."""
    out = _git(gdir, "ls-tree", "-r", "--full-tree", commit, "--", path.rstrip("/"))
    rows = []
    for line in out.decode().splitlines():
        meta, p = line.split("\t", 1)
        mode, kind, blob = meta.split()
        if kind == "blob":
            rows.append((p, blob))
    if not rows:
        raise MissingAsset(f"no file '{path}' at commit {commit}")
    if not path.endswith("/") and (len(rows) != 1 or rows[0][0] != path):
        raise MissingAsset(f"'{path}' at commit {commit} is not a single file")
    return rows


def _read_blobs(gdir, blob_ids):
    """{blob id: bytes} through one `git cat-file --batch`; absent objects raise, naming them."""
    out = _git(gdir, "cat-file", "--batch", input_bytes="".join(f"{b}\n" for b in blob_ids).encode())
    data, i = {}, 0
    for b in blob_ids:
        nl = out.index(b"\n", i)
        header = out[i:nl].decode().split()
        if len(header) < 3 or header[1] == "missing":
            data[b] = None
            i = nl + 1
            continue
        size = int(header[2])
        data[b] = out[nl + 1:nl + 1 + size]
        i = nl + 1 + size + 1
    return data


def extract(src, verbose=True):
    """Write and verify every file of `src` into its cache folder; returns the folder."""
    stamp = src.src_dir / ".verified"
    want = sources.sha256_bytes((sources.SCENES / src.name / "SOURCE").read_bytes())
    if stamp.exists() and stamp.read_text().strip() == want:
        return src.src_dir
    gdir = _check_snapshot(src)
    for entry in src.files:
        rows = _blobs(gdir, src.commit, entry.path)
        blobs = _read_blobs(gdir, [b for _, b in rows])
        absent = [p for p, b in rows if blobs[b] is None]
        if absent:
            raise MissingAsset(
                f"scene '{src.name}': the snapshot of {src.repository} lacks {len(absent)} file(s) of "
                f"commit {src.commit} (e.g. {absent[0]}; snapshots leave out files of 4 MiB and more): "
                f"a complete clone of github:{src.repository} at that commit is needed at {gdir}")
        digests = []
        for p, b in rows:
            data = blobs[b]
            dest = src.src_dir / p
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_bytes(data)
            digests.append((p[len(entry.path):] if entry.is_folder else p, sources.sha256_bytes(data)))
        got = sources.folder_digest(digests) if entry.is_folder else digests[0][1]
        if got != entry.sha256:
            raise MissingAsset(f"scene '{src.name}': checksum of {entry.path} at {src.commit} is {got}, "
                               f"SOURCE records {entry.sha256}")
        if verbose:
            print(f"  {src.name}: {entry.path} ({len(rows)} file{'s' if len(rows) != 1 else ''}) ok", flush=True)
    stamp.write_text(want + "\n")
    return src.src_dir


def checksum_lines(name, paths):
    """'sha256  path' lines for a SOURCE file, computed from the snapshot."""
    src = sources.read_source(name, require_files=False)
    gdir = _check_snapshot(src)
    lines = []
    for path in paths:
        rows = _blobs(gdir, src.commit, path)
        blobs = _read_blobs(gdir, [b for _, b in rows])
        absent = [p for p, b in rows if blobs[b] is None]
        if absent:
            raise MissingAsset(f"absent from the snapshot: {', '.join(absent)}")
        digests = [(p[len(path):] if path.endswith("/") else p, sources.sha256_bytes(blobs[b])) for p, b in rows]
        lines.append(f"  {sources.folder_digest(digests) if path.endswith('/') else digests[0][1]}  {path}")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenes", nargs="*", help="scene names (default: all)")
    ap.add_argument("--checksums", nargs="+", metavar=("SCENE", "PATH"),
                    help="print SOURCE lines for these paths of SCENE's repository and commit")
    a = ap.parse_args(argv)
    try:
        if a.checksums:
            print("\n".join(checksum_lines(a.checksums[0], a.checksums[1:])))
            return 0
        for name in a.scenes or sources.scene_names():
            extract(sources.read_source(name))
    except MissingAsset as e:
        print(f"fetch_assets: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
