"""Avatar spec strings (``default``, ``default:height=1.8,gender=female,…``, ``makehuman:…,age=40``,
``path/to/avatar.glb``) → avatars.

The one place that knows every kind of avatar: :mod:`renderer.avatar` (the base and the default figure),
:mod:`renderer.gltf` (skinned .glb files) and :mod:`renderer.makehuman` (MakeHuman bodies, written as .glb)
import only downwards, so none imports another.
"""

from __future__ import annotations

import getpass
import tempfile
from dataclasses import asdict
from pathlib import Path

from .avatar import Avatar, AvatarAttributes, AvatarError, default_avatar
from .cache import content_key
from .gltf import load_glb
from .makehuman import ANNY_REQUIREMENT, builder_version, write_makehuman_glb

BODY_CACHE = Path(tempfile.gettempdir()) / f"gaitweb-bodies-{getpass.getuser()}"  # one per user: files are 0600


def spec_values(spec: str, items: str) -> dict[str, str]:
    """The ``key=value,…`` items of a spec string (``spec`` named in the error)."""
    values = {}
    for item in filter(None, (p.strip() for p in items.split(","))):
        key, eq, value = item.partition("=")
        if not eq:
            raise AvatarError(f"avatar spec item {item!r} is not key=value (in {spec!r})")
        values[key.strip()] = value
    return values


def makehuman_avatar(attributes: AvatarAttributes, cache: Path | None = None) -> Avatar:
    """The participant's MakeHuman body as a rigged avatar, its .glb made once per set of attributes and
    kept in ``cache`` (default ``BODY_CACHE``), keyed by the attributes, the data and the builder's code."""
    cache = cache or BODY_CACHE
    key = content_key("makehuman-body", data=ANNY_REQUIREMENT, builder=builder_version(), **asdict(attributes))
    path = cache / f"{key}.glb"
    if not path.is_file():
        cache.mkdir(parents=True, exist_ok=True)
        write_makehuman_glb(attributes, path)
    return load_glb(path)


def attributes_avatar(attributes: AvatarAttributes | dict) -> Avatar:
    """The figure the attributes ask for (``body``): the capsule figure or a MakeHuman body."""
    if isinstance(attributes, dict):
        attributes = AvatarAttributes.from_mapping(attributes)
    return makehuman_avatar(attributes) if attributes.body == "makehuman" else default_avatar(attributes)


def parse_avatar_spec(spec: str, joint_map: str | Path | None = None) -> Avatar:
    """``default`` | ``default:height=1.8,build=0.6,gender=female,skin=#c58c85[,body=makehuman,age=40]`` |
    ``makehuman[:…]`` (``default:body=makehuman,…``) | a ``.glb`` path."""
    spec = spec.strip()
    kind, _, items = spec.partition(":")
    if kind in ("default", "makehuman"):   # makehuman:… is default:body=makehuman,…
        return attributes_avatar({**({"body": kind} if kind == "makehuman" else {}), **spec_values(spec, items)})
    path = Path(spec)
    if path.suffix.lower() in (".glb", ".gltf"):
        return load_glb(path, joint_map=joint_map)
    raise AvatarError(f"avatar spec {spec!r} is neither 'default[:key=value,…]', 'makehuman[:key=value,…]' "
                      "nor a .glb file")
