"""The `SOURCE` file of a validation scene: where its assets come from, and how to check them.

A SOURCE file is text for people with a few machine-read lines:

    repository: owner/name          (GitHub)
    commit: <40 hex digits>
    licence: ...                    (free text, any number of lines of key: value follow)
    files:
      <sha256>  <path in the repository>
      <sha256>  <folder>/           (a folder: sha256 of its manifest, see `folder_digest`)

Everything before `files:` is key: value (a key may repeat; lines starting with '#' and
blank lines are ignored); every line after `files:` is one checksum entry.
"""
import hashlib
import os
import pathlib
from dataclasses import dataclass, field

ROOT = pathlib.Path(__file__).resolve().parent
SCENES = ROOT / "scenes"


def cache_root():
    """$LC_CACHE/validate (LC_CACHE defaults to /var/cache/lightcuts, as the Blender binaries)."""
    return pathlib.Path(os.environ.get("LC_CACHE", "/var/cache/lightcuts")) / "validate"


def mirror_root():
    """Where the tool library's `fetch` puts repository snapshots (bare git directories)."""
    return pathlib.Path(os.environ.get("LC_MIRROR", "/work/.mirror"))


@dataclass
class Entry:
    sha256: str
    path: str  # in the repository; a trailing '/' marks a folder

    @property
    def is_folder(self):
        return self.path.endswith("/")


@dataclass
class Source:
    name: str
    fields: dict = field(default_factory=dict)  # key -> list of values
    files: list = field(default_factory=list)

    @property
    def repository(self):
        return self.fields["repository"][0]

    @property
    def commit(self):
        return self.fields["commit"][0]

    def get(self, key, default=""):
        return " ".join(self.fields.get(key, [default]))

    @property
    def src_dir(self):
        """The extracted files, at their repository paths."""
        return cache_root() / self.name / "src"


def scene_names():
    return sorted(p.name for p in SCENES.iterdir() if (p / "SOURCE").is_file() and (p / "import_scene.py").is_file())


def read_source(name, require_files=True):
    path = SCENES / name / "SOURCE"
    src = Source(name)
    in_files = False
    for n, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if in_files:
            parts = line.split(None, 1)
            if len(parts) != 2 or len(parts[0]) != 64:
                raise ValueError(f"{path}:{n}: expected '<sha256>  <path>', got {raw!r}")
            src.files.append(Entry(parts[0].lower(), parts[1].strip()))
            continue
        if line == "files:":
            in_files = True
            continue
        key, sep, value = line.partition(":")
        if not sep:
            raise ValueError(f"{path}:{n}: expected 'key: value', got {raw!r}")
        src.fields.setdefault(key.strip().lower(), []).append(value.strip())
    for key in ("repository", "commit", "licence"):
        if key not in src.fields:
            raise ValueError(f"{path}: no '{key}:' line")
    if require_files and not src.files:
        raise ValueError(f"{path}: no files listed after 'files:'")
    return src


def sha256_bytes(data):
    return hashlib.sha256(data).hexdigest()


def folder_manifest(entries):
    """The text a folder's checksum is taken over: one 'sha256  relative/path' line per file,
    sorted by path (so the order files come out of git does not matter)."""
    return "".join(f"{digest}  {rel}\n" for rel, digest in sorted(entries))


def folder_digest(entries):
    """entries: iterable of (path relative to the folder, sha256 of its bytes)."""
    return sha256_bytes(folder_manifest(entries).encode())
