"""The stage: floor with a subtle grid, soft lights, blob shadows and a camera at a fixed side or
three-quarter view that tracks the walkers' smoothed progress, rendered offscreen with pyrender.

Everything that decides what a frame looks like is in :class:`RenderSettings`, so two clips rendered
with equal settings (the two halves of a pair) share camera, light and timing.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass

import numpy as np
import trimesh
from scipy.ndimage import gaussian_filter1d

from motion import Motion
from motion.errors import GaitwebError
from motion.motion import joint_transforms

from .avatar import Avatar, RigidAvatar, parse_colour
from .gl import offscreen_renderer, ordered_scene, pyrender_module


class RenderSettingsError(GaitwebError):
    """A render setting (size, rate, view, colour) is invalid."""


VIEWS = {"side": 90.0, "three-quarter": 45.0, "front": 0.0}  # camera azimuth from the walking direction, degrees
#: How the camera moves: ``track`` rides along beside the walker (the stimuli), ``pan`` stands still and turns
#: to follow the walker, ``fixed`` stands still and frames the whole walk (how a phone on a tripod films).
CAMERAS = ("track", "pan", "fixed")


@dataclass(frozen=True)
class RenderSettings:
    """Frame size (even), output rate, camera view, how much of the walk to show, and colours."""

    width: int = 640
    height: int = 360
    fps: float = 30.0
    view: str = "side"
    cycles: int | None = None  # None: the whole walk; N: N gait cycles from the first detected one
    yfov_deg: float = 30.0
    framing: float = 1.45  # visible height / avatar height
    background: str = "#dde3ea"
    floor: str = "#c3c7cc"
    grid: str = "#aeb3b9"
    grid_spacing_m: float = 0.5
    camera: str = "track"

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16 or self.width % 2 or self.height % 2:
            raise RenderSettingsError(f"frame size {self.width}x{self.height} must be even and at least 16x16")
        if self.camera not in CAMERAS:
            raise RenderSettingsError(f"camera {self.camera!r} must be one of {', '.join(CAMERAS)}")
        if self.view not in VIEWS:
            raise RenderSettingsError(f"view {self.view!r} must be one of {', '.join(VIEWS)}")
        if not (1.0 <= self.fps <= 240.0):
            raise RenderSettingsError(f"fps={self.fps} must be between 1 and 240")
        if self.cycles is not None and self.cycles < 1:
            raise RenderSettingsError(f"cycles={self.cycles} must be at least 1")
        for name in ("background", "floor", "grid"):
            parse_colour(getattr(self, name), name)

    @classmethod
    def parse_size(cls, text: str) -> tuple[int, int]:
        """``"640x360"`` → (640, 360)."""
        try:
            w, h = (int(x) for x in text.lower().split("x"))
        except ValueError:
            raise RenderSettingsError(f"size {text!r} is not WIDTHxHEIGHT like 640x360") from None
        return w, h

    def as_dict(self) -> dict:
        """The settings as a dict; the default ``camera`` is left out so that clip cache keys made before
        it existed stay valid."""
        settings = asdict(self)
        if settings["camera"] == "track":
            del settings["camera"]
        return settings


@dataclass(frozen=True)
class Actor:
    """An avatar and a motion already retargeted to its skeleton (and resampled to the clip rate)."""

    avatar: Avatar
    motion: Motion


def camera_path(motions: list[Motion], fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed horizontal centre path (F, 3) of the walkers' pelvises (σ = 0.5 s, so sway and bob do not
    shake the camera) and the overall walking direction (unit, horizontal)."""
    paths = np.mean([m.pelvis_trajectory() for m in motions], axis=0)
    # a straight line at constant speed, plus the slow part of what departs from it: no lag at the clip's
    # ends (where plain smoothing would hold the camera back) and speed changes are still followed
    t = np.arange(len(paths), dtype=np.float64)
    design = np.stack([np.ones_like(t), t], axis=1)
    coef, *_ = np.linalg.lstsq(design, paths, rcond=None)
    trend = design @ coef
    centre = trend + gaussian_filter1d(paths - trend, sigma=max(fps * 0.5, 1.0), axis=0, mode="nearest")
    centre[:, 1] = 0.0
    direction = np.mean([m.walking_direction() for m in motions], axis=0)
    norm = np.linalg.norm(direction)
    direction = direction / norm if norm > 1e-6 else np.array([0.0, 0.0, 1.0])
    return centre, direction


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera pose (4×4, OpenGL: looks down its −Z, Y up) at ``eye`` looking at ``target``."""
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, up, back, eye
    return pose


def camera_poses(centre: np.ndarray, direction: np.ndarray, subject_height: float,
                 settings: RenderSettings, spread: float = 0.0) -> np.ndarray:
    """(F, 4, 4) camera poses: at the view's azimuth on the walker's right (so a side view shows the walk
    left to right), far enough that ``framing × height`` fills the frame, or that walkers up to ``spread``
    metres from the centre fit across it, aimed at mid-body. ``settings.camera`` says whether it rides along
    (track), stands at the walk's middle and turns to follow (pan), or stands still framing it all (fixed)."""
    azimuth = np.radians(VIEWS[settings.view])
    right = np.cross(direction, [0.0, 1.0, 0.0])  # the walker's right when facing ``direction``
    offset_dir = np.cos(azimuth) * direction + np.sin(azimuth) * right
    visible = max(settings.framing * subject_height, (2 * spread + 1.0) * settings.height / settings.width)
    half_fov = np.radians(settings.yfov_deg) / 2
    distance = visible / 2 / np.tan(half_fov)
    target_y = 0.5 * subject_height
    eye_y = 0.55 * subject_height
    targets = centre + np.array([0.0, target_y, 0.0])
    eyes = targets + offset_dir * distance + np.array([0.0, eye_y - target_y, 0.0])
    if settings.camera != "track":
        middle = 0.5 * (centre.min(axis=0) + centre.max(axis=0))
        if settings.camera == "fixed":  # far enough that the whole walk (and a margin) fits across the frame
            across = np.abs((centre - middle) @ np.cross(offset_dir, [0.0, 1.0, 0.0])).max() + 0.8
            half_width = np.arctan(np.tan(half_fov) * settings.width / settings.height)
            distance = max(distance, across / np.tan(half_width) + np.abs((centre - middle) @ offset_dir).max())
            targets = np.broadcast_to(middle + np.array([0.0, target_y, 0.0]), targets.shape)
        eyes = np.broadcast_to(middle + offset_dir * distance + np.array([0.0, eye_y, 0.0]), eyes.shape)
    poses = np.empty((len(centre), 4, 4))
    for f, (eye, target) in enumerate(zip(eyes, targets, strict=True)):  # cheap next to rendering a frame
        poses[f] = look_at(eye.copy(), target.copy())
    return poses


def _coloured(mesh: trimesh.Trimesh, colour: tuple[float, float, float]) -> trimesh.Trimesh:
    mesh.visual.vertex_colors = np.tile(np.append(np.array(colour) * 255, 255).astype(np.uint8), (len(mesh.vertices), 1))
    return mesh


def floor_mesh(path: np.ndarray, settings: RenderSettings, margin: float = 20.0,
               fade: tuple[float, float] = (3.0, 10.0)) -> trimesh.Trimesh:
    """Floor quad around the walk ``path`` (F, 3) with grid lines every ``grid_spacing_m`` (thin quads 2 mm
    above it, cut into short pieces) that fade into the floor between ``fade`` metres from the path, so the
    grid shows speed near the walker without shimmering in the distance. The grid is fixed in world
    coordinates while the camera tracks: that is what makes speed visible."""
    lo, hi = path[:, [0, 2]].min(axis=0) - margin, path[:, [0, 2]].max(axis=0) + margin
    (x0, z0), (x1, z1) = lo, hi
    floor = trimesh.Trimesh(vertices=[[x0, 0, z0], [x1, 0, z0], [x1, 0, z1], [x0, 0, z1]],
                            faces=[[0, 2, 1], [0, 3, 2]], process=False)
    floor_colour = np.array(parse_colour(settings.floor, "floor"))
    floor = _coloured(floor, tuple(floor_colour))
    step, half_width, piece = settings.grid_spacing_m, 0.006, 0.5
    ticks_x = np.arange(np.ceil(x0 / step), np.floor(x1 / step) + 1) * step
    ticks_z = np.arange(np.ceil(z0 / step), np.floor(z1 / step) + 1) * step
    along_x, along_z = np.arange(x0, x1, piece), np.arange(z0, z1, piece)
    # pieces of lines at constant x (running along z) and at constant z (running along x), as (x, z) corners
    tx, sz = np.meshgrid(ticks_x, along_z, indexing="ij")
    a = np.stack([[tx - half_width, sz], [tx + half_width, sz], [tx + half_width, sz + piece],
                  [tx - half_width, sz + piece]], axis=0).reshape(4, 2, -1)
    tz, sx = np.meshgrid(ticks_z, along_x, indexing="ij")
    b = np.stack([[sx, tz - half_width], [sx + piece, tz - half_width], [sx + piece, tz + half_width],
                  [sx, tz + half_width]], axis=0).reshape(4, 2, -1)
    corners = np.concatenate([a, b], axis=2).transpose(2, 0, 1)  # (Q, 4, 2)
    xz = corners.reshape(-1, 2)
    distance = _distance_to_path(xz, path[:, [0, 2]])
    keep = (distance.reshape(-1, 4) < fade[1]).any(axis=1)
    corners, distance = corners[keep], distance.reshape(-1, 4)[keep].ravel()
    vertices = np.zeros((len(corners) * 4, 3))
    vertices[:, 0], vertices[:, 1], vertices[:, 2] = corners[..., 0].ravel(), 0.002, corners[..., 1].ravel()
    base = np.arange(len(corners))[:, None] * 4
    faces = np.vstack([base + [0, 2, 1], base + [0, 3, 2]])
    faces = np.vstack([faces, faces[:, ::-1]])  # both windings, so the pieces show whatever their orientation
    weight = np.clip((distance - fade[0]) / (fade[1] - fade[0]), 0.0, 1.0)[:, None]
    colours = np.array(parse_colour(settings.grid, "grid")) * (1 - weight) + floor_colour * weight
    grid = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    grid.visual.vertex_colors = np.hstack([colours * 255, np.full((len(colours), 1), 255)]).astype(np.uint8)
    return trimesh.util.concatenate([floor, grid])


def _distance_to_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (N,) of 2-D points to the segment from the path's first to its last point."""
    start, end = path[0], path[-1]
    span = end - start
    length2 = float(span @ span)
    t = np.zeros(len(points)) if length2 < 1e-12 else np.clip((points - start) @ span / length2, 0.0, 1.0)
    return np.linalg.norm(points - (start + t[:, None] * span), axis=1)


def shadow_mesh(radius: float, floor_colour: tuple[float, float, float]) -> trimesh.Trimesh:
    """A soft round blob shadow: a disc whose vertex colour fades from dark to the floor colour."""
    rings, segments = 6, 32
    angles = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    r = np.linspace(0, 1, rings + 1)[1:]
    ring_xyz = np.stack([np.outer(r, np.cos(angles)), np.full((rings, segments), 0.004),
                         np.outer(r, np.sin(angles))], axis=-1).reshape(-1, 3) * [radius, 1, radius]
    vertices = np.vstack([[0, 0.004, 0], ring_xyz])
    faces = [[0, 1 + (k + 1) % segments, 1 + k] for k in range(segments)]
    for ring in range(rings - 1):
        a, b = 1 + ring * segments, 1 + (ring + 1) * segments
        for k in range(segments):
            k1 = (k + 1) % segments
            faces += [[a + k, a + k1, b + k1], [a + k, b + k1, b + k]]
    shade = np.concatenate([[0.0], np.repeat(r, segments)]) ** 1.5
    dark = np.array(floor_colour) * 0.55
    colours = dark + (np.array(floor_colour) - dark) * shade[:, None]
    mesh = trimesh.Trimesh(vertices=vertices, faces=np.array(faces), process=False)
    mesh.visual.vertex_colors = np.hstack([colours * 255, np.full((len(vertices), 1), 255)]).astype(np.uint8)
    return mesh


def opaque_material(pyrender, roughness: float = 0.85):
    """Non-metallic opaque material whose colour comes from the vertex colours."""
    return pyrender.MetallicRoughnessMaterial(metallicFactor=0.0, roughnessFactor=roughness, alphaMode="OPAQUE",
                                              baseColorFactor=[1.0, 1.0, 1.0, 1.0])


def vertex_coloured_mesh(pyrender, mesh: trimesh.Trimesh, material):
    """pyrender mesh keeping trimesh vertex colours (``Mesh.from_trimesh`` drops them once a material is
    given) with smooth vertex normals; colours passed as floats."""
    colours = np.asarray(mesh.visual.vertex_colors, dtype=np.float32)[:, :3] / 255.0
    primitive = pyrender.Primitive(positions=mesh.vertices, normals=mesh.vertex_normals, color_0=colours,
                                   indices=mesh.faces, material=material)
    return pyrender.Mesh([primitive])


class _PosedActor:
    """An actor's nodes in one pyrender scene and how to pose them at a frame."""

    def __init__(self, actor: Actor, scene, pyrender, floor_colour):
        self.actor = actor
        self.scene = scene
        self.pyrender = pyrender
        self.transforms = joint_transforms(actor.motion, actor.avatar.skeleton.rest_positions())
        self.pelvis = actor.motion.pelvis_trajectory()
        shadow = vertex_coloured_mesh(pyrender, shadow_mesh(0.22 * actor.avatar.height / 1.75, floor_colour),
                                      opaque_material(pyrender, 1.0))
        self.shadow_node = scene.add(shadow)
        self.skin_node = None
        if isinstance(actor.avatar, RigidAvatar):
            material = opaque_material(pyrender)
            self.part_nodes = [(part.joint, scene.add(vertex_coloured_mesh(pyrender, part.mesh, material)))
                               for part in actor.avatar.parts]
        else:
            self.part_nodes = []
            self.skin_frames = actor.avatar.deformed(self.transforms)
            self.material = actor.avatar.pyrender_material(pyrender)

    def pose(self, frame: int) -> None:
        pose = np.eye(4)
        pose[[0, 2], 3] = self.pelvis[frame, [0, 2]]
        self.scene.set_pose(self.shadow_node, pose)
        if self.part_nodes:
            for joint, node in self.part_nodes:
                self.scene.set_pose(node, self.transforms[frame, joint])
            return
        if self.skin_node is not None:  # pyrender ignores mutated positions: replace the primitive
            self.scene.remove_node(self.skin_node)
        mesh = self.actor.avatar.pyrender_mesh(self.pyrender, self.material, *self.skin_frames(frame))
        self.skin_node = self.scene.add(mesh)


def render_frames(actors: list[Actor], settings: RenderSettings) -> Iterator[np.ndarray]:
    """Yield (height, width, 3) uint8 frames of the actors walking; all motions must share fps and length."""
    pyrender = pyrender_module()
    n_frames = min(a.motion.n_frames for a in actors)
    bg = parse_colour(settings.background, "background")
    floor_colour = parse_colour(settings.floor, "floor")
    scene = ordered_scene(bg_color=[*bg, 1.0], ambient_light=[0.38, 0.38, 0.4])
    motions = [a.motion[:n_frames] for a in actors]
    centre, direction = camera_path(motions, settings.fps)
    subject_height = max(a.avatar.height for a in actors)
    floor = floor_mesh(centre, settings)
    scene.add(vertex_coloured_mesh(pyrender, floor, opaque_material(pyrender, 1.0)))
    posed = [_PosedActor(Actor(a.avatar, m), scene, pyrender, floor_colour) for a, m in zip(actors, motions, strict=True)]
    key = look_at(np.array([-2.0, 4.0, 3.0]), np.zeros(3))
    fill = look_at(np.array([3.0, 2.0, -1.0]), np.zeros(3))
    scene.add(pyrender.DirectionalLight(color=[1.0, 0.98, 0.95], intensity=2.6), pose=key)
    scene.add(pyrender.DirectionalLight(color=[0.9, 0.93, 1.0], intensity=1.2), pose=fill)
    spread = max(float(np.linalg.norm((m.pelvis_trajectory() - centre)[:, [0, 2]], axis=1).max()) for m in motions)
    poses = camera_poses(centre, direction, subject_height, settings, spread if len(motions) > 1 else 0.0)
    camera = pyrender.PerspectiveCamera(yfov=np.radians(settings.yfov_deg), aspectRatio=settings.width / settings.height,
                                        znear=0.05, zfar=200.0)
    camera_node = scene.add(camera, pose=poses[0])
    renderer = offscreen_renderer(settings.width, settings.height)
    for f in range(n_frames):
        for p in posed:
            p.pose(f)
        scene.set_pose(camera_node, poses[f])
        color, _ = renderer.render(scene)
        yield color
