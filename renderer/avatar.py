"""Avatars: the base class and a parametric default figure built from a participant's attributes (the
spec strings that name avatars are parsed in :mod:`renderer.specs`).

Every avatar carries a rest-pose :class:`~motion.Skeleton` in canonical joint names (rest rotations are
the identity, so offsets are in world axes, metres, Y up, facing +Z, soles on y = 0). A motion retargeted
to that skeleton poses the avatar through :func:`motion.motion.joint_transforms`: each joint's rigid motion away from
its rest pose, which moves rigid parts directly and drives linear blend skinning.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import asdict, dataclass, fields
from functools import cached_property

import numpy as np
import trimesh

from motion import Skeleton
from motion.contacts import FOOT_JOINTS
from motion.errors import GaitwebError
from motion.walker import FEMININITY, GENDERS


class AvatarError(GaitwebError):
    """An avatar spec, attribute or file is invalid."""


_HEX = re.compile(r"^#?([0-9a-fA-F]{6})$")
HAIR_STYLES = ("short", "long", "none")
BODIES = ("capsule", "makehuman")  # the parametric capsule figure below; a MakeHuman body (renderer.makehuman)


def parse_colour(value: str, field_name: str) -> tuple[float, float, float]:
    """``#rrggbb`` → floats in [0, 1] (pyrender divides integer colours by 255; we never pass ints)."""
    match = _HEX.match(value.strip())
    if not match:
        raise AvatarError(f"avatar attribute {field_name}={value!r} is not a colour like #c58c85")
    h = match.group(1)
    return tuple(int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4))


@dataclass(frozen=True)
class AvatarAttributes:
    """What a participant tells us about their look. Heights in metres; ``build`` 0 = slim … 1 = heavy."""

    height: float = 1.75
    build: float = 0.5
    gender: str = "neutral"
    skin: str = "#d8a98a"
    hair: str = "#3b2a20"
    top: str = "#4a6fa5"
    bottom: str = "#2e3440"
    shoes: str = "#1e1e1e"
    hair_style: str = ""  # empty: long for female presentation, short otherwise
    body: str = "capsule"     # which figure: one of BODIES
    age: float | None = None  # years; shapes a MakeHuman body (30 when not given), not the capsule

    def __post_init__(self) -> None:
        if not (1.0 <= self.height <= 2.3):
            raise AvatarError(f"avatar attribute height={self.height} must be between 1.0 and 2.3 metres")
        if not (0.0 <= self.build <= 1.0):
            raise AvatarError(f"avatar attribute build={self.build} must be between 0 and 1")
        if self.gender not in GENDERS:
            raise AvatarError(f"avatar attribute gender={self.gender!r} must be one of {', '.join(GENDERS)}")
        if self.hair_style and self.hair_style not in HAIR_STYLES:
            raise AvatarError(f"avatar attribute hair_style={self.hair_style!r} must be one of "
                              f"{', '.join(HAIR_STYLES)}")
        for name in ("skin", "hair", "top", "bottom", "shoes"):
            parse_colour(getattr(self, name), name)
        if self.body not in BODIES:
            raise AvatarError(f"avatar attribute body={self.body!r} must be one of {', '.join(BODIES)}")
        if self.age is not None and not (1.0 <= self.age <= 120.0):
            raise AvatarError(f"avatar attribute age={self.age:g} must be between 1 and 120 years")

    @classmethod
    def from_mapping(cls, values: dict) -> AvatarAttributes:
        """Attributes from a dict of strings or numbers (a spec string, a form, a manifest); None is unset."""
        known = {f.name: f for f in fields(cls)}
        kwargs = {}
        for key, raw in values.items():
            key = key.strip().replace("-", "_")
            if key not in known:
                raise AvatarError(f"unknown avatar attribute {key!r} (known: {', '.join(known)})")
            if raw is None:
                continue
            if known[key].type in ("float", "float | None"):
                try:
                    kwargs[key] = float(raw)
                except (TypeError, ValueError):
                    raise AvatarError(f"avatar attribute {key}={raw!r} is not a number") from None
            else:
                kwargs[key] = str(raw).strip().lower() if key in ("gender", "hair_style", "body") else str(raw).strip()
        return cls(**kwargs)

    @property
    def femininity(self) -> float:
        return FEMININITY[self.gender]

    @property
    def resolved_hair_style(self) -> str:
        return self.hair_style or ("long" if self.gender == "female" else "short")


SOLE_HEIGHT = 0.03  # m: rest-pose vertices of the feet this close to the floor can touch it


class Avatar:
    """Base of all avatars: a rest skeleton in canonical names and a content hash for caches."""

    name: str
    skeleton: Skeleton

    def sole_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Points of the feet that can touch the floor: skin weights (P, J) and rest positions (P, 3), so
        their height in any pose is Σ wⱼ · (Tⱼ · p). Retargeting puts the lowest of them on the floor."""
        raise NotImplementedError

    def content_hash(self) -> str:
        raise NotImplementedError

    @cached_property
    def height(self) -> float:
        """Standing height (floor to the top of the mesh) in metres."""
        raise NotImplementedError


@dataclass(eq=False)
class RigidPart:
    """A mesh in rest-pose world coordinates (with vertex colours) that moves rigidly with one joint."""

    joint: int
    mesh: trimesh.Trimesh


class RigidAvatar(Avatar):
    """An avatar made of smooth rigid parts, one merged mesh per joint (few draw calls, no skinning)."""

    def __init__(self, name: str, skeleton: Skeleton, parts: list[RigidPart], identity: str):
        self.name = name
        self.skeleton = skeleton
        self.parts = parts
        self._identity = identity

    def content_hash(self) -> str:
        return hashlib.sha256(f"rigid-avatar:{self._identity}:{self.skeleton.content_hash()}".encode()).hexdigest()

    @cached_property
    def height(self) -> float:
        return float(max(p.mesh.bounds[1, 1] for p in self.parts))

    def sole_points(self) -> tuple[np.ndarray, np.ndarray]:
        feet = {self.skeleton.index(n) for n in FOOT_JOINTS if n in self.skeleton.canonical}
        points, joints = [], []
        for part in self.parts:
            if part.joint in feet:
                low = part.mesh.vertices[part.mesh.vertices[:, 1] < SOLE_HEIGHT]
                points.append(low)
                joints += [part.joint] * len(low)
        weights = np.zeros((len(joints), self.skeleton.n_joints))
        weights[np.arange(len(joints)), joints] = 1.0
        return weights, np.vstack(points)

    def __repr__(self) -> str:
        return f"RigidAvatar({self.name!r}, {len(self.parts)} parts, height={self.height:.2f} m)"


# ------------------------------------------------------------------ default figure
def default_skeleton(attributes: AvatarAttributes) -> Skeleton:
    """Canonical skeleton with anthropometric proportions (Drillis & Contini segment fractions of height),
    arms hanging slightly away from the body, soles on y = 0, facing +Z (+X is the figure's left)."""
    H, w = attributes.height, attributes.femininity
    hip = H * (0.049 + 0.007 * w)
    shoulder = H * (0.118 - 0.012 * w)
    sy = 0.815 * H
    central = {
        "pelvis": (0.0, 0.545 * H, 0.0), "spine": (0.0, 0.62 * H, -0.008 * H), "chest": (0.0, 0.72 * H, -0.004 * H),
        "neck": (0.0, 0.835 * H, -0.008 * H), "head": (0.0, 0.875 * H, 0.0),
    }
    sided = {
        "hip": (hip, 0.525 * H, 0.0), "knee": (hip, 0.285 * H, 0.006 * H), "ankle": (hip, 0.039 * H, -0.012 * H),
        "toe": (hip + 0.008 * H, 0.012 * H, 0.085 * H),
        "clavicle": (0.025 * H, sy - 0.01 * H, -0.004 * H), "shoulder": (shoulder, sy, -0.006 * H),
        "elbow": (shoulder + 0.018 * H, sy - 0.186 * H, -0.012 * H),
        "wrist": (shoulder + 0.03 * H, sy - 0.332 * H, 0.004 * H),
        "hand": (shoulder + 0.033 * H, sy - 0.383 * H, 0.008 * H),
    }
    parent_of = {"pelvis": None, "spine": "pelvis", "chest": "spine", "neck": "chest", "head": "neck",
                 "hip": "pelvis", "knee": "hip", "ankle": "knee", "toe": "ankle", "clavicle": "chest",
                 "shoulder": "clavicle", "elbow": "shoulder", "wrist": "elbow", "hand": "wrist"}
    names: list[str] = []
    positions: list[tuple[float, float, float]] = []
    parents: list[int] = []

    def add(name: str, pos: tuple[float, float, float], parent: str | None) -> None:
        names.append(name)
        positions.append(pos)
        parents.append(-1 if parent is None else names.index(parent))

    for part in ("pelvis", "spine", "chest", "neck", "head"):
        add(part, central[part], parent_of[part])
    for side, sign in (("left", 1.0), ("right", -1.0)):
        for part in ("hip", "knee", "ankle", "toe", "clavicle", "shoulder", "elbow", "wrist", "hand"):
            x, y, z = sided[part]
            parent = parent_of[part]
            add(f"{side}_{part}", (sign * x, y, z), parent if parent in central else f"{side}_{parent}")
    world = np.array(positions)
    offsets = world.copy()
    offsets[1:] -= world[np.array(parents[1:])]
    return Skeleton(names, np.array(parents), offsets)


_SPHERE = trimesh.creation.icosphere(subdivisions=2)


def _blob(centres: list[np.ndarray], radii: list[float], colour: tuple[float, float, float],
          scale: np.ndarray | None = None) -> trimesh.Trimesh:
    """Smooth convex blob: the hull of spheres (two spheres make a tapered capsule); ``scale`` squashes
    each sphere into an ellipsoid."""
    unit = _SPHERE.vertices if scale is None else _SPHERE.vertices * scale
    points = np.vstack([np.asarray(c) + r * unit for c, r in zip(centres, radii, strict=True)])
    hull = trimesh.convex.convex_hull(points)
    hull.visual.vertex_colors = np.tile(np.append(np.array(colour) * 255, 255).astype(np.uint8), (len(hull.vertices), 1))
    return hull


def default_avatar(attributes: AvatarAttributes | dict | None = None) -> RigidAvatar:
    """A smooth parametric human (tapered limbs, rounded torso, head with nose and hair, shoes) rigged to
    the canonical skeleton built from the participant's attributes."""
    if attributes is None:
        attributes = AvatarAttributes()
    elif isinstance(attributes, dict):
        attributes = AvatarAttributes.from_mapping(attributes)
    a = attributes
    skeleton = default_skeleton(a)
    rest = skeleton.rest_positions()
    P = {name: rest[i] for i, name in enumerate(skeleton.names)}
    s = a.height / 1.75
    g = 0.8 + 0.45 * a.build
    w = a.femininity
    colour = {k: parse_colour(getattr(a, k), k) for k in ("skin", "hair", "top", "bottom", "shoes")}
    parts: dict[str, list[trimesh.Trimesh]] = {}

    def add(joint: str, mesh: trimesh.Trimesh) -> None:
        parts.setdefault(joint, []).append(mesh)

    def v(*xyz: float) -> np.ndarray:
        return np.array(xyz) * s

    for side in ("left", "right"):
        def j(part: str, side: str = side) -> np.ndarray:
            return P[f"{side}_{part}"]

        add(f"{side}_hip", _blob([j("hip"), j("knee")], [s * g * (0.074 + 0.01 * w), s * g * 0.05], colour["bottom"]))
        add(f"{side}_knee", _blob([j("knee"), j("ankle")], [s * g * 0.048, s * 0.032], colour["bottom"]))
        ankle, toe = j("ankle"), j("toe")
        heel = np.array([ankle[0], 0.028 * s, ankle[2] - 0.05 * s])
        ball = np.array([toe[0], 0.026 * s, toe[2]])
        add(f"{side}_ankle", _blob([heel, ankle, ball], [0.028 * s, 0.034 * s, 0.026 * s], colour["shoes"]))
        add(f"{side}_toe", _blob([ball, ball + v(0.0, -0.006, 0.05)], [0.026 * s, 0.02 * s], colour["shoes"]))
        add(f"{side}_shoulder", _blob([j("shoulder"), j("elbow")], [s * g * 0.047, s * g * 0.037], colour["top"]))
        add(f"{side}_elbow", _blob([j("elbow"), j("wrist")], [s * g * 0.035, s * 0.026], colour["skin"]))
        hand_tip = j("hand") + (j("hand") - j("wrist")) * 0.6
        add(f"{side}_wrist", _blob([j("wrist"), j("hand"), hand_tip], [s * 0.025, s * 0.03, s * 0.022],
                                   colour["skin"], scale=np.array([0.7, 1.0, 1.0])))
    hips = [P["left_hip"], P["right_hip"]]
    add("pelvis", _blob([*hips, P["pelvis"] + v(0, 0.03, -0.01)],
                        [s * g * (0.088 + 0.014 * w)] * 2 + [s * g * 0.11], colour["bottom"]))
    add("spine", _blob([P["pelvis"] + v(0, 0.05, -0.005), P["spine"]],
                       [s * g * (0.108 + 0.008 * w), s * g * (0.112 - 0.01 * w)], colour["top"]))
    shoulder_tops = [P["left_shoulder"] + v(-0.035, 0.0, 0.0), P["right_shoulder"] + v(0.035, 0.0, 0.0)]
    chest_blobs = [P["spine"], P["chest"], *shoulder_tops]
    chest_radii = [s * g * (0.112 - 0.01 * w), s * g * (0.125 - 0.012 * w), s * g * 0.06, s * g * 0.06]
    if w > 0.5:
        chest_blobs += [P["chest"] + v(sx, 0.005, 0.06) for sx in (0.05, -0.05)]
        chest_radii += [s * g * 0.06] * 2
    add("chest", _blob(chest_blobs, chest_radii, colour["top"]))
    add("neck", _blob([P["neck"] + v(0, -0.02, 0), P["head"] + v(0, 0.02, 0.005)], [s * 0.045, s * 0.042],
                      colour["skin"]))
    head_centre = P["head"] + v(0.0, 0.062, 0.012)
    head_scale = np.array([0.082, 0.11, 0.098]) / 0.11
    add("head", _blob([head_centre], [0.11 * s], colour["skin"], scale=head_scale))
    add("head", _blob([head_centre + v(0.0, -0.01, 0.095)], [0.017 * s], colour["skin"]))
    style = a.resolved_hair_style
    if style != "none":
        cap = head_centre + 0.118 * s * _SPHERE.vertices * (head_scale * 1.04)
        keep = (cap[:, 1] > head_centre[1] + 0.01 * s) | (cap[:, 2] < head_centre[2] - 0.02 * s)
        points = cap[keep & (cap[:, 1] > head_centre[1] - (0.11 if style == "long" else 0.045) * s)]
        if style == "long":
            points = np.vstack([points, head_centre + v(0.0, -0.16, -0.07) + 0.06 * s * _SPHERE.vertices
                                * np.array([1.2, 0.5, 0.6])])
        hair = trimesh.convex.convex_hull(points)
        hair.visual.vertex_colors = np.tile(np.append(np.array(colour["hair"]) * 255, 255).astype(np.uint8),
                                            (len(hair.vertices), 1))
        add("head", hair)
    rigid = [RigidPart(skeleton.index(joint), trimesh.util.concatenate(meshes)) for joint, meshes in parts.items()]
    identity = ",".join(f"{k}={v}" for k, v in sorted(asdict(a).items()) if k not in ("body", "age"))  # no pixel of it
    return RigidAvatar(f"default:{identity}", skeleton, rigid, identity)
