"""Readers for the scene descriptions that come with the validation assets (only what the
import scripts use; geometry itself always goes through Blender's importers).

- GLSL-PathTracer `.scene` files: blocks `kind [name] { key value ... }`.
- Mitsuba 0.5 XML: shapes (obj files) with their BSDF and emitter, BSDFs, the sensor.
"""
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field


@dataclass
class Block:
    kind: str
    name: str
    values: dict  # key -> list of strings

    def floats(self, key, default=None):
        v = self.values.get(key)
        return default if v is None else tuple(float(x) for x in v)

    def float(self, key, default=None):
        v = self.floats(key)
        return default if v is None else v[0]

    def str(self, key, default=None):
        v = self.values.get(key)
        return default if v is None else " ".join(v)


def read_glsl_scene(path):
    """[Block] of a GLSL-PathTracer scene file, in file order (kinds lower-cased)."""
    text = re.sub(r"#[^\n]*", "", open(path, encoding="utf-8").read())
    blocks = []
    for m in re.finditer(r"(\w+)[ \t]*(\w*)\s*\{([^}]*)\}", text):
        values = {}
        for line in m.group(3).splitlines():
            parts = line.split()
            if parts:
                values[parts[0].lower()] = parts[1:]
        blocks.append(Block(m.group(1).lower(), m.group(2), values))
    return blocks


@dataclass
class MitsubaBsdf:
    id: str
    kind: str  # the innermost BSDF type (twosided wrappers removed)
    reflectance: tuple = None  # constant RGB
    texture: str = None  # bitmap file name (the first found)
    texture_scale: tuple = None
    twosided: bool = False


@dataclass
class MitsubaShape:
    kind: str
    filename: str = None
    bsdf: str = None
    radiance: tuple = None  # area emitter
    translate: tuple = (0.0, 0.0, 0.0)


@dataclass
class MitsubaScene:
    bsdfs: dict = field(default_factory=dict)
    shapes: list = field(default_factory=list)


def _rgb(el):
    return tuple(float(x) for x in el.get("value").replace(",", " ").split())


def read_mitsuba(path):
    """Shapes and BSDFs of a Mitsuba 0.5 scene (the subset the Sponza scene uses)."""
    root = ET.parse(path).getroot()
    scene = MitsubaScene()
    for b in root.findall("bsdf"):
        bsdf = MitsubaBsdf(b.get("id"), b.get("type"))
        inner = b
        while inner.get("type") == "twosided" and inner.find("bsdf") is not None:
            bsdf.twosided = True
            inner = inner.find("bsdf")
        bsdf.kind = inner.get("type")
        for rgb in inner.findall("rgb"):
            if rgb.get("name") in ("reflectance", "diffuseReflectance"):
                bsdf.reflectance = _rgb(rgb)
        tex = inner.find("texture")
        if tex is not None:
            fn = tex.find("string[@name='filename']")
            bsdf.texture = fn.get("value").replace("\\\\", "/").replace("\\", "/") if fn is not None else None
            sc = tex.find("rgb[@name='scale']")
            bsdf.texture_scale = _rgb(sc) if sc is not None else None
        scene.bsdfs[bsdf.id] = bsdf
    for s in root.findall("shape"):
        shape = MitsubaShape(s.get("type"))
        fn = s.find("string[@name='filename']")
        shape.filename = fn.get("value") if fn is not None else None
        ref = s.find("ref")
        shape.bsdf = ref.get("id") if ref is not None else None
        em = s.find("emitter")
        if em is not None and em.find("rgb[@name='radiance']") is not None:
            shape.radiance = _rgb(em.find("rgb[@name='radiance']"))
        tr = s.find("transform/translate")
        if tr is not None:
            shape.translate = tuple(float(tr.get(k, 0.0)) for k in "xyz")
        scene.shapes.append(shape)
    return scene
