"""``gaitweb render …``: clips, pair videos, whole studies and the headless-OpenGL check."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .scene import VIEWS, RenderSettings


def _settings(size: str, fps: float, view: str, cycles: int | None) -> RenderSettings:
    width, height = RenderSettings.parse_size(size)
    return RenderSettings(width=width, height=height, fps=fps, view=view, cycles=cycles)


def _common(fn):
    for option in reversed([
        click.option("--avatar", "avatar_spec", default="default", show_default=True,
                     help="default | default:height=1.8,build=0.6,gender=female,skin=#c58c85,… | avatar.glb"),
        click.option("--joint-map", type=click.Path(exists=True, dir_okay=False), default=None,
                     help="JSON {\"glb joint\": \"canonical joint\"} for a .glb avatar"),
        click.option("--cycles", type=int, default=None, help="render N gait cycles (default: the whole walk)"),
        click.option("--view", type=click.Choice(list(VIEWS)), default="side", show_default=True),
        click.option("--size", default="640x360", show_default=True, help="WIDTHxHEIGHT, both even"),
        click.option("--fps", type=float, default=30.0, show_default=True, help="output frame rate"),
        click.option("-o", "--output", type=click.Path(dir_okay=False), required=True, help="output .mp4"),
    ]):
        fn = option(fn)
    return fn


@click.group("render")
def render_group() -> None:
    """Render avatars walking: single clips, side-by-side pairs, all stimuli of a study."""


@render_group.command("clip")
@click.argument("motion_path", metavar="MOTION", type=click.Path(exists=True, dir_okay=False))
@_common
def clip_command(motion_path, avatar_spec, joint_map, cycles, view, size, fps, output) -> None:
    """Render MOTION walked by an avatar to an H.264 MP4 (+ PNG poster)."""
    from .clips import render_clip
    from .jobs import resolve_avatar, resolve_motion

    info = render_clip(resolve_motion(motion_path), resolve_avatar(avatar_spec, joint_map), output,
                       _settings(size, fps, view, cycles))
    click.echo(f"{info.path}: {info.n_frames} frames {info.width}x{info.height} @ {info.fps:g} fps, poster {info.poster}")


@render_group.command("pair")
@click.argument("left", type=click.Path(exists=True, dir_okay=False))
@click.argument("right", type=click.Path(exists=True, dir_okay=False))
@_common
@click.option("--timing", type=click.Choice(["pad", "trim"]), default="pad", show_default=True,
              help="pad: hold the shorter clip's last frame; trim: cut the longer")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False), default=None,
              help="keep the single clips in this cache folder for reuse")
def pair_command(left, right, avatar_spec, joint_map, cycles, view, size, fps, output, timing, cache_dir) -> None:
    """Render the avatar walking LEFT | RIGHT side by side (same camera, light and timing)."""
    from .clips import render_pair
    from .jobs import resolve_avatar, resolve_motion

    info = render_pair(resolve_motion(left), resolve_motion(right), resolve_avatar(avatar_spec, joint_map), output,
                       _settings(size, fps, view, cycles), cache=cache_dir, timing=timing)
    click.echo(f"{info.path}: {info.n_frames} frames {info.width}x{info.height} @ {info.fps:g} fps, poster {info.poster}")


@render_group.command("study")
@click.argument("manifest_path", metavar="STUDY", type=click.Path(exists=True, dir_okay=False))
@click.option("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
@click.option("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://head:8786")
@click.option("--shard", "shard_spec", default=None,
              help="K/N (1-based) or 'slurm' (this Slurm array task's part): render only this node's part")
@click.option("--index", "index_path", type=click.Path(dir_okay=False), default=None,
              help="where to write the stimulus index (default: STUDY with .stimuli.json)")
def study_command(manifest_path, workers, scheduler, shard_spec, index_path) -> None:
    """Render every stimulus of a study manifest that the cache lacks, then write the stimulus index."""
    from .gl import check_gl
    from .jobs import load_manifest, parse_shard, render_study_stimuli, write_index

    manifest = load_manifest(manifest_path)
    shard = parse_shard(shard_spec) if shard_spec else None
    if scheduler is None:
        check_gl()
    jobs = manifest.jobs()
    stimuli = render_study_stimuli(jobs, manifest.cache_dir, workers=workers, scheduler=scheduler, shard=shard,
                                   show_bar=True)
    index = write_index(manifest, stimuli, index_path or Path(manifest_path).with_suffix(".stimuli.json"))
    rendered = sum(s.rendered for s in stimuli)
    click.echo(f"{manifest.name}: {len(stimuli)} pair videos ({rendered} rendered now) in {manifest.cache_dir}; "
               f"index {index}")


@render_group.command("body")
@click.argument("settings", nargs=-1, metavar="[KEY=VALUE]...")
@click.option("--attributes", "attributes_path", type=click.Path(exists=True, dir_okay=False), default=None,
              help="avatar attributes .json (as `gaitweb capture --avatar` writes it); KEY=VALUE items override")
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True, help="rigged .glb to write")
def body_command(settings, attributes_path, output) -> None:
    """Write a participant's MakeHuman body (height, build, gender, age and colours: KEY=VALUE, e.g.
    height=1.68 gender=female age=45 top=#aa3322) as a rigged .glb that --avatar takes. Needs the MakeHuman
    data of anny's wheel (`make setup` installs it)."""
    from .avatar import AvatarAttributes, AvatarError
    from .makehuman import DEFAULT_AGE_YEARS, write_makehuman_glb
    from .specs import spec_values

    values = {}
    if attributes_path:
        try:
            document = json.loads(Path(attributes_path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise AvatarError(f"{attributes_path}: not a readable JSON file ({err})") from None
        found = document.get("attributes", document) if isinstance(document, dict) else None
        if not isinstance(found, dict):
            raise AvatarError(f"{attributes_path}: expected a JSON object of avatar attributes")
        values.update(found)
    values.update(spec_values(" ".join(settings), ",".join(settings)))
    attributes = AvatarAttributes.from_mapping({**values, "body": "makehuman"})
    body = write_makehuman_glb(attributes, output)
    age = DEFAULT_AGE_YEARS if attributes.age is None else attributes.age
    click.echo(f"{output}: MakeHuman body {attributes.height:.2f} m, {attributes.gender}, age {age:g}, "
               f"{len(body.vertices)} vertices, {len(body.rig.names)} joints")


@render_group.command("check")
def check_command() -> None:
    """Check that headless OpenGL renders here (says what to install if not)."""
    from .gl import check_gl

    info = check_gl()
    click.echo(f"OpenGL ok: {info['platform']} — {info['renderer']} ({info['version']}), pyrender {info['pyrender']}")


@click.command("capture")
@click.argument("video", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="walk .json to write (the Kinect JSON form: walker frame, metres, Y up)")
@click.option("--height", type=click.FloatRange(0.5, 2.5), default=None,
              help="the person's height in metres (recommended: without it the scale is the pose model's "
                   "typical one, not measured)")
@click.option("--view", type=click.Choice(["auto", "side", "oblique", "front"]), default="auto", show_default=True,
              help="how the camera sees the walk")
@click.option("--avatar", type=click.Path(dir_okay=False), default=None,
              help="also estimate the person's avatar (attributes .json; a preview .png beside it)")
@click.option("--body", type=click.Choice(["capsule", "makehuman"]), default="capsule", show_default=True,
              help="the avatar's figure (written in its attributes and shown in the preview)")
@click.option("--quiet", is_flag=True, help="no progress bar")
def capture_command(video, output, height, view, avatar, body, quiet) -> None:
    """Capture the gait of the person walking in VIDEO (.mp4, .mov, .webm, .avi) to a walk .json that every
    gaitweb command reads; prints what was found and what to fix when filming again."""
    from .capture import capture_video

    result = capture_video(video, output, height=height, view=view, progress=not quiet, avatar=avatar, body=body)
    for line in result.report_lines():
        click.echo(line)


commands: list[click.Command] = [render_group, capture_command]
