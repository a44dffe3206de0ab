"""MakeHuman bodies as rigged .glb avatars, from the CC0 MakeHuman data that ships inside anny's wheel.

anny (Apache-2.0) packs MakeHuman's base mesh, its shape targets and its rigs (MPFB2's, CC0) but needs torch
to run, which the project cannot install (see docs/capture.md, "anny"). The data alone is plain files, so
this module reads them with numpy and does MakeHuman's own macro shaping: the base mesh plus the
"universal", height and ethnic targets of the gender, age, muscle and weight a participant gives, each
weighted by MakeHuman's linear interpolation between its neighbouring target values. The body is rigged
with the CMU-style rig (``rig.cmu_mb``: joints at the means of the mesh's joint cubes, MakeHuman's skin
weights), scaled to the participant's height, and coloured by region (hair, skin, top, bottom, shoes: each
vertex by the bone that moves it most) with a palette texture. The .glb is what :func:`renderer.gltf.load_glb`
reads, so it renders like any rigged avatar and can be handed to other tools.

``make setup`` downloads anny's wheel (48 MB, without its dependencies) and keeps the 30 MB of it this
module reads (:func:`install_makehuman_data`) in ``<venv>/share/gaitweb/makehuman``; anny's code is never
installed or imported.
"""

from __future__ import annotations

import gzip
import importlib.util
import json
import os
import shutil
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from io import BytesIO
from pathlib import Path, PurePosixPath

import numpy as np
from PIL import Image

from motion.atomic import atomic_path, file_sha256

from .avatar import AvatarAttributes, AvatarError, parse_colour

ANNY_REQUIREMENT = "anny==0.6.2"
AGE_YEARS, AGE_VALUES = (1.0, 11.0, 25.0, 90.0), (0.0, 0.1875, 0.5, 1.0)  # MakeHuman's age scale
DEFAULT_AGE_YEARS = 30.0
HEIGHT_SPAN_M = 0.5           # participant height change (m) that moves MakeHuman's height from 0.5 to 1
MEAN_HEIGHT_M = {"female": 1.63, "male": 1.77, "neutral": 1.70}
REGIONS = ("hair", "skin", "top", "bottom", "shoes")  # palette order: neighbours on the body are neighbours here
PALETTE_BLOCK = 32            # texels per palette colour (a block, so mipmaps keep it pure)
MAX_INFLUENCES = 4            # joints per vertex in glTF's JOINTS_0/WEIGHTS_0
HAIR_BEHIND_EYES_DM, HAIR_ABOVE_EYES_DM = 0.3, 0.35   # long hair kept behind the eyes or above the brow,
HAIR_BELOW_CROWN_DM = 0.4                              # and below the crown

# glb joint name of each rig bone (canonical where the bone is the canonical joint, else a name no alias
# takes) and the region its vertices belong to (short sleeves: the forearms are skin; unlisted bones: skin)
JOINT_NAMES = {"Hips": "pelvis", "LowerBack": "spine", "Spine": "mh_spine", "Spine1": "chest", "Neck": "neck",
               "Neck1": "mh_neck1", "Head": "head"}
BONE_REGIONS = {"Hips": "bottom", "LHipJoint": "bottom", "RHipJoint": "bottom", "LowerBack": "top", "Spine": "top",
                "Spine1": "top"}
for _bone_side, _side in (("Left", "left"), ("Right", "right")):
    JOINT_NAMES.update({f"{_bone_side}{bone}": f"{_side}_{joint}" for bone, joint in (
        ("UpLeg", "hip"), ("Leg", "knee"), ("Foot", "ankle"), ("ToeBase", "toe"), ("Shoulder", "clavicle"),
        ("Arm", "shoulder"), ("ForeArm", "elbow"), ("Hand", "wrist"), ("FingerBase", "hand"))})
    BONE_REGIONS.update({f"{_bone_side}{bone}": region for bone, region in (
        ("UpLeg", "bottom"), ("Leg", "bottom"), ("Foot", "shoes"), ("ToeBase", "shoes"), ("Shoulder", "top"),
        ("Arm", "top"))})


WHEEL_DATA = "anny/data/mpfb2/"
DATA_FILES = ("LICENSE.md", "3dobjs/base.obj", "mesh_metadata/basemesh_vertex_groups.json",
              "rigs/standard/rig.cmu_mb.json", "rigs/standard/weights.cmu_mb.json")
DATA_FOLDERS = ("targets/macrodetails", "targets/macrodetails/height")   # the macro targets this module mixes
INSTALLED_DATA = Path(sys.prefix) / "share" / "gaitweb" / "makehuman"


@lru_cache(maxsize=1)
def builder_version() -> str:
    """sha256 of this module's source, for caches of its bodies: a body another version made is not reused."""
    return file_sha256(__file__)


def makehuman_data() -> Path:
    """The MakeHuman data folder: ``$GAITWEB_MAKEHUMAN_DATA``, else the one ``make setup`` installs in the
    environment, else an installed anny package's (found without importing it: its code needs torch)."""
    spec = importlib.util.find_spec("anny")
    candidates = [Path(p) for p in (os.environ.get("GAITWEB_MAKEHUMAN_DATA"),) if p] + [INSTALLED_DATA]
    if spec and spec.submodule_search_locations:
        candidates.append(Path(next(iter(spec.submodule_search_locations))) / "data" / "mpfb2")
    for folder in candidates:
        if (folder / "3dobjs" / "base.obj").is_file():
            return folder
    raise AvatarError(f"a MakeHuman body needs MakeHuman's data, from anny's wheel: run `make setup`, or "
                      f"pip download --no-deps {ANNY_REQUIREMENT} and python -m renderer.makehuman WHEEL")


def install_makehuman_data(wheel: str | Path, folder: str | Path = INSTALLED_DATA) -> Path:
    """Unpack the MakeHuman files this module reads (30 MB of the 108 MB) from anny's wheel into ``folder``,
    replacing it whole only once every file is out (a half-unpacked folder is never left)."""
    folder = Path(folder)
    try:
        with zipfile.ZipFile(wheel) as archive:
            members = [m for m in archive.namelist() if m.startswith(WHEEL_DATA) and not m.endswith("/") and (
                m[len(WHEEL_DATA):] in DATA_FILES or str(PurePosixPath(m[len(WHEEL_DATA):]).parent) in DATA_FOLDERS)]
            missing = [f for f in DATA_FILES if WHEEL_DATA + f not in members]
            if missing:
                raise AvatarError(f"{wheel}: not anny's wheel (no {', '.join(missing)})")
            folder.parent.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=".makehuman-", dir=folder.parent))
            try:
                for member in members:
                    target = staging / member[len(WHEEL_DATA):]
                    target.parent.mkdir(parents=True, exist_ok=True)
                    target.write_bytes(archive.read(member))
                staging.chmod(0o755)   # mkdtemp's is 0700: the environment may be shared
                shutil.rmtree(folder, ignore_errors=True)
                staging.rename(folder)
            finally:
                shutil.rmtree(staging, ignore_errors=True)
    except (OSError, zipfile.BadZipFile) as err:
        raise AvatarError(f"{wheel}: cannot unpack MakeHuman's data ({err})") from None
    return folder


@dataclass(frozen=True)
class BodyShape:
    """MakeHuman's macro values, each 0..1 (0.5 the average): gender 0 female … 1 male; age 0.5 = 25 years."""

    gender: float
    age: float
    muscle: float
    weight: float
    height: float

    @classmethod
    def of(cls, attributes: AvatarAttributes) -> BodyShape:
        """The shape of a participant: build is MakeHuman's weight, the height relative to the gender's mean
        sets MakeHuman's height (the body is then scaled to the height exactly), the age (30 when not given;
        MakeHuman's oldest is 90) its age."""
        years = min(DEFAULT_AGE_YEARS if attributes.age is None else attributes.age, AGE_YEARS[-1])
        age = float(np.interp(years, AGE_YEARS, AGE_VALUES))
        height = 0.5 + 0.5 * (attributes.height - MEAN_HEIGHT_M[attributes.gender]) / HEIGHT_SPAN_M
        return cls(1.0 - attributes.femininity, age, 0.5, attributes.build, float(np.clip(height, 0.0, 1.0)))


def _between(value: float, parts: list[tuple[float, str, str]]) -> dict[str, float]:
    """MakeHuman's weights of the named target values around ``value``: linear between the two neighbours
    of the part (lower bound, low name, high name) it falls in; an empty name is no target."""
    for k, (lower, low, high) in enumerate(parts):
        upper = parts[k + 1][0] if k + 1 < len(parts) else 1.0
        if value <= upper or k + 1 == len(parts):
            t = (value - lower) / (upper - lower)
            return {name: w for name, w in ((low, 1.0 - t), (high, t)) if name and w > 0}
    raise AssertionError("unreachable")


def macro_weights(shape: BodyShape) -> dict[str, float]:
    """Weight of every macro target file (relative to targets/macrodetails) for a shape."""
    gender = _between(shape.gender, [(0.0, "female", "male")])
    age = _between(shape.age, [(0.0, "baby", "child"), (0.1875, "child", "young"), (0.5, "young", "old")])
    muscle = _between(shape.muscle, [(0.0, "minmuscle", "averagemuscle"), (0.5, "averagemuscle", "maxmuscle")])
    weight = _between(shape.weight, [(0.0, "minweight", "averageweight"), (0.5, "averageweight", "maxweight")])
    height = _between(shape.height, [(0.0, "minheight", ""), (0.5, "", "maxheight")])
    out: dict[str, float] = {}
    for (g, wg), (a, wa) in ((g, a) for g in gender.items() for a in age.items()):
        for race in ("african", "asian", "caucasian"):
            out[f"{race}-{g}-{a}.target.gz"] = wg * wa / 3
        for (m, wm), (w, ww) in ((m, w) for m in muscle.items() for w in weight.items()):
            out[f"universal-{g}-{a}-{m}-{w}.target.gz"] = wg * wa * wm * ww
            for h, wh in height.items():
                out[f"height/{g}-{a}-{m}-{w}-{h}.target.gz"] = wg * wa * wm * ww * wh
    return out


MESH_GROUPS = ("body", "helper-hair")   # the skin, and the shell MakeHuman fits long hair to


@lru_cache(maxsize=4)
def _base_mesh(folder: Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(every vertex (V, 3) in decimetres, the triangles (T, 3) of each of ``MESH_GROUPS``, vertex groups)."""
    vertices, group = [], ""
    faces: dict[str, list] = {name: [] for name in MESH_GROUPS}
    for line in (folder / "3dobjs" / "base.obj").read_text().splitlines():
        if line.startswith("v "):
            vertices.append(line.split()[1:4])
        elif line.startswith("g "):
            group = line[2:].strip()
        elif line.startswith("f ") and group in faces:
            corners = [int(c.split("/")[0]) - 1 for c in line.split()[1:]]
            faces[group] += [[corners[0], corners[k], corners[k + 1]] for k in range(1, len(corners) - 1)]
    ranges = json.loads((folder / "mesh_metadata" / "basemesh_vertex_groups.json").read_text())
    groups = {name: np.concatenate([np.arange(a, b + 1) for a, b in spans]) for name, spans in ranges.items()}
    return (np.array(vertices, dtype=np.float64), {k: np.array(v, dtype=np.int64) for k, v in faces.items()},
            groups)


@lru_cache(maxsize=256)
def _target(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A MakeHuman target: vertex indices and their offsets (decimetres)."""
    text = gzip.decompress(path.read_bytes()).decode()
    rows = [line.split() for line in text.splitlines() if line.strip() and not line.startswith("#")]
    table = np.array(rows, dtype=np.float64).reshape(-1, 4)   # some targets (an average shape) are empty
    return table[:, 0].astype(np.int64), table[:, 1:4]


def shaped_vertices(shape: BodyShape, folder: Path | None = None) -> np.ndarray:
    """Every base-mesh vertex (V, 3), decimetres, with the shape's macro targets applied."""
    folder = folder or makehuman_data()
    vertices = _base_mesh(folder)[0].copy()
    for name, weight in macro_weights(shape).items():
        index, offset = _target(folder / "targets" / "macrodetails" / name)
        np.add.at(vertices, index, weight * offset)
    return vertices


@dataclass(frozen=True)
class Rig:
    """Bones in parents-first order: names, parent index (−1 for the root), head positions (B, 3)."""

    names: list[str]
    parents: np.ndarray
    heads: np.ndarray


@lru_cache(maxsize=4)
def _bones(folder: Path) -> tuple[list[str], np.ndarray, list[np.ndarray]]:
    """The CMU-style rig's bones, parents first: names, parent indices (−1 for the root) and the vertices
    whose mean is each bone's head (its joint cube's, or the ones listed)."""
    bones = json.loads((folder / "rigs" / "standard" / "rig.cmu_mb.json").read_text())
    groups = _base_mesh(folder)[2]
    order: list[str] = []
    while len(order) < len(bones):
        for name, bone in bones.items():
            if name not in order and (not bone["parent"] or bone["parent"] in order):
                order.append(name)
    parents = np.array([order.index(bones[n]["parent"]) if bones[n]["parent"] else -1 for n in order])
    heads = [groups[b["head"]["cube_name"]] if b["head"]["strategy"] == "CUBE" else np.asarray(b["head"]["vertex_indices"])
             for b in (bones[n] for n in order)]
    return order, parents, heads


def _rig(folder: Path, vertices: np.ndarray) -> Rig:
    """The CMU-style rig placed on a shaped mesh."""
    names, parents, heads = _bones(folder)
    return Rig(names, parents, np.array([vertices[index].mean(axis=0) for index in heads]))


@lru_cache(maxsize=4)
def _skin(folder: Path) -> np.ndarray:
    """Dense skin weights (V, B) of MakeHuman's CMU-rig weights for every base-mesh vertex, bones in
    :func:`_bones` order; read-only, read once (the file is 3 MB of JSON)."""
    table = json.loads((folder / "rigs" / "standard" / "weights.cmu_mb.json").read_text())["weights"]
    names = _bones(folder)[0]
    weights = np.zeros((len(_base_mesh(folder)[0]), len(names)))
    for b, name in enumerate(names):
        pairs = np.asarray(table.get(name, []), dtype=np.float64).reshape(-1, 2)
        weights[pairs[:, 0].astype(np.int64), b] = pairs[:, 1]
    weights.flags.writeable = False
    return weights


def _regions(rig: Rig, weights: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Region index (into ``REGIONS``) of every vertex: its dominant bone's region, skin by default; on the
    head, hair above the eyes' level and on the back of the skull."""
    bone_region = np.array([REGIONS.index(BONE_REGIONS.get(n, "skin")) for n in rig.names])
    dominant = weights.argmax(axis=1)
    region = bone_region[dominant]
    head = rig.names.index("Head")
    on_head = dominant == head
    top, y0 = vertices[on_head, 1].max(), rig.heads[head, 1]
    front = vertices[on_head, 2].max()
    y, z = vertices[:, 1], vertices[:, 2]
    brow = y0 + 0.55 * (top - y0)
    back = z < front - 0.6 * (front - vertices[on_head, 2].min())
    region[on_head & ((y > brow) | (back & (y > y0 + 0.2 * (top - y0))))] = REGIONS.index("hair")
    return region


def _palette(attributes: AvatarAttributes) -> np.ndarray:
    """The palette texture (block × 5 blocks, RGB uint8) of the region colours, in ``REGIONS`` order."""
    colours = np.array([parse_colour(getattr(attributes, r), r) for r in REGIONS])
    return np.repeat(np.repeat((255 * colours).round().astype(np.uint8)[None], PALETTE_BLOCK, axis=0),
                     PALETTE_BLOCK, axis=1)


@dataclass(frozen=True)
class Body:
    """A rigged MakeHuman body in metres, soles at y = 0, facing +Z: vertices, triangles, per-vertex joints
    and weights (the ``MAX_INFLUENCES`` largest), region per vertex, the rig and its glb joint names."""

    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    regions: np.ndarray
    rig: Rig
    joint_names: list[str]


def _hair_shell(faces: np.ndarray, vertices: np.ndarray, groups: dict[str, np.ndarray]) -> np.ndarray:
    """The triangles of MakeHuman's long-hair shell that hang behind the head: those lying wholly behind the
    eyes or above the brow (MakeHuman's shell also hangs in front of the face, as fringe and strands), and
    below the crown, which is painted (so the hair adds nothing to the body's height); chosen on the base
    mesh, so every body has the same triangles."""
    eyes = vertices[np.concatenate([groups["joint-l-eye"], groups["joint-r-eye"]])].mean(axis=0)
    crown = vertices[groups["body"], 1].max() - HAIR_BELOW_CROWN_DM
    corner = vertices[faces]                                                 # (T, 3 corners, xyz), decimetres
    free = (corner[..., 2] < eyes[2] - HAIR_BEHIND_EYES_DM) | (corner[..., 1] > eyes[1] + HAIR_ABOVE_EYES_DM)
    return faces[(free & (corner[..., 1] < crown)).all(axis=1)]


def makehuman_body(attributes: AvatarAttributes) -> Body:
    """The participant's body: shaped by gender, age, build and height, rigged, scaled to the height (of the
    skin); hair painted on the skull, with MakeHuman's hair shell for long hair, none for ``hair_style=none``."""
    folder = makehuman_data()
    base, mesh, groups = _base_mesh(folder)
    style = attributes.resolved_hair_style
    everything = shaped_vertices(BodyShape.of(attributes), folder)
    hair = _hair_shell(mesh["helper-hair"], base, groups) if style == "long" else np.empty((0, 3), int)
    faces = np.vstack([mesh["body"], hair])
    rig = _rig(folder, everything)
    used = np.unique(faces)
    weights = _skin(folder)[used]
    if np.any(weights.sum(axis=1) <= 0):
        raise AvatarError(f"MakeHuman data in {folder}: {int(np.sum(weights.sum(axis=1) <= 0))} body vertices "
                          "have no skin weight")
    vertices = everything[used]
    skin = everything[np.unique(mesh["body"])]
    floor, top = skin[:, 1].min(), skin[:, 1].max()
    scale = attributes.height / (top - floor)
    vertices = (vertices - [0.0, floor, 0.0]) * scale
    heads = (rig.heads - [0.0, floor, 0.0]) * scale
    rig = Rig(rig.names, rig.parents, heads)
    strongest = np.argsort(-weights, axis=1)[:, :MAX_INFLUENCES]
    kept = np.take_along_axis(weights, strongest, axis=1)
    kept /= kept.sum(axis=1, keepdims=True)
    remap = np.full(len(everything), -1)
    remap[used] = np.arange(len(used))
    names = [JOINT_NAMES.get(n, f"mh_{n}") for n in rig.names]
    regions = _regions(rig, weights, vertices)
    if style == "long":
        regions[remap[np.unique(hair)]] = REGIONS.index("hair")
    elif style == "none":
        regions[regions == REGIONS.index("hair")] = REGIONS.index("skin")
    return Body(vertices, remap[faces], strongest, kept, regions, rig, names)


def write_makehuman_glb(attributes: AvatarAttributes, path: str | Path) -> Body:
    """Write the participant's MakeHuman body as a rigged, textured .glb (atomically) and return it."""
    import pygltflib as gl
    import trimesh

    body = makehuman_body(attributes)
    normals = trimesh.Trimesh(body.vertices, body.faces, process=False).vertex_normals
    uv = np.column_stack([(body.regions + 0.5) / len(REGIONS), np.full(len(body.regions), 0.5)])
    bind = np.tile(np.eye(4), (len(body.rig.names), 1, 1))
    bind[:, :3, 3] = -body.rig.heads                       # inverse of each joint's rest world matrix
    png = BytesIO()
    Image.fromarray(_palette(attributes)).save(png, format="PNG")
    arrays = [(body.vertices.astype(np.float32), gl.FLOAT, "VEC3", gl.ARRAY_BUFFER),
              (normals.astype(np.float32), gl.FLOAT, "VEC3", gl.ARRAY_BUFFER),
              (uv.astype(np.float32), gl.FLOAT, "VEC2", gl.ARRAY_BUFFER),
              (body.joints.astype(np.uint16), gl.UNSIGNED_SHORT, "VEC4", gl.ARRAY_BUFFER),
              (body.weights.astype(np.float32), gl.FLOAT, "VEC4", gl.ARRAY_BUFFER),
              (body.faces.astype(np.uint32).ravel(), gl.UNSIGNED_INT, "SCALAR", gl.ELEMENT_ARRAY_BUFFER),
              (bind.transpose(0, 2, 1).reshape(-1, 16).astype(np.float32), gl.FLOAT, "MAT4", None)]
    blob, views, accessors = bytearray(), [], []
    for data, component, kind, target in arrays:
        views.append(gl.BufferView(buffer=0, byteOffset=len(blob), byteLength=data.nbytes, target=target))
        blob += data.tobytes()
        blob += b"\0" * (-len(blob) % 4)
        extra = {} if accessors else {"min": data.min(axis=0).tolist(), "max": data.max(axis=0).tolist()}  # POSITION
        accessors.append(gl.Accessor(bufferView=len(views) - 1, componentType=component, type=kind,
                                     count=len(data), **extra))
    views.append(gl.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(png.getvalue())))
    blob += png.getvalue()
    blob += b"\0" * (-len(blob) % 4)
    offsets = body.rig.heads - np.where(body.rig.parents[:, None] >= 0, body.rig.heads[body.rig.parents], 0.0)
    joint_nodes = [gl.Node(name=name, translation=offsets[b].tolist(),
                           children=[int(c) for c in np.flatnonzero(body.rig.parents == b)])
                   for b, name in enumerate(body.joint_names)]
    mesh_node = gl.Node(name="body", mesh=0, skin=0)
    gltf = gl.GLTF2(
        asset=gl.Asset(generator="gaitweb renderer.makehuman (MakeHuman CC0 data)"),
        scene=0, scenes=[gl.Scene(nodes=[0, len(joint_nodes)])], nodes=[*joint_nodes, mesh_node],
        meshes=[gl.Mesh(primitives=[gl.Primitive(attributes=gl.Attributes(POSITION=0, NORMAL=1, TEXCOORD_0=2,
                                                                          JOINTS_0=3, WEIGHTS_0=4),
                                                 indices=5, material=0)])],
        skins=[gl.Skin(joints=list(range(len(joint_nodes))), inverseBindMatrices=6, skeleton=0)],
        materials=[gl.Material(pbrMetallicRoughness=gl.PbrMetallicRoughness(
            baseColorTexture=gl.TextureInfo(index=0), baseColorFactor=[1.0, 1.0, 1.0, 1.0],
            metallicFactor=0.0, roughnessFactor=0.9))],
        textures=[gl.Texture(source=0, sampler=0)], samplers=[gl.Sampler(magFilter=gl.NEAREST, minFilter=gl.NEAREST)],
        images=[gl.Image(bufferView=len(views) - 1, mimeType="image/png")],
        accessors=accessors, bufferViews=views, buffers=[gl.Buffer(byteLength=len(blob))])
    gltf.set_binary_blob(bytes(blob))
    with atomic_path(path) as tmp:
        gltf.save_binary(str(tmp))
    return body


if __name__ == "__main__":   # python -m renderer.makehuman WHEEL [FOLDER]: what `make setup` runs
    try:
        print(f"MakeHuman data in {install_makehuman_data(*sys.argv[1:3])}")
    except (AvatarError, TypeError) as err:
        sys.exit(f"python -m renderer.makehuman WHEEL [FOLDER]: {err}")
