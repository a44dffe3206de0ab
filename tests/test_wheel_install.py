"""The project installs as a package: a built wheel, installed (not editable) into a fresh virtual environment,
carries everything the commands need (templates, shaders, joint maps, migrations, static files).

The fresh environment gets gaitweb from the wheel alone; its dependencies come from the test run's own
environment through a ``.pth`` line (a path only: no other project's ``.pth`` hooks run), so the test needs
no download. Commands run from an empty folder so that the checkout is not on the path.
"""

from __future__ import annotations

import os
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = [pytest.mark.slow, pytest.mark.render, pytest.mark.xdist_group("wheel")]


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict:
    """A fresh venv holding the built wheel; returns its paths and a clean environment for subprocesses."""
    tmp = tmp_path_factory.mktemp("wheel")
    # outside the checkout and without PYTHONPATH: pip must not take the checkout's egg-info for an install
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    wheels = tmp / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w",
                    str(wheels), str(ROOT)], check=True, capture_output=True, text=True, timeout=300,
                   cwd=tmp, env=env)
    wheel = next(wheels.glob("gaitweb-*.whl"))
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps",
                    str(wheel)], check=True, capture_output=True, text=True, timeout=300, cwd=tmp, env=env)
    purelib = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  check=True, capture_output=True, text=True).stdout.strip())
    dependencies = [p for p in {sysconfig.get_paths()["purelib"], *site.getsitepackages()} if Path(p).is_dir()]
    (purelib / "zz_test_dependencies.pth").write_text("\n".join(dependencies) + "\n")
    env["PATH"] = f"{venv / 'bin'}:{env.get('PATH', '')}"
    work = tmp / "work"
    work.mkdir()
    return {"venv": venv, "python": python, "purelib": purelib, "env": env, "cwd": work}


def run_installed(installed: dict, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    return subprocess.run([str(installed["venv"] / "bin" / "gaitweb"), *args], cwd=installed["cwd"],
                          env=installed["env"], capture_output=True, text=True, timeout=timeout)


def test_wheel_carries_the_package_data(installed):
    purelib = installed["purelib"]
    for wanted in ("templates/base.html", "templates/participant/trial.html", "templates/researcher/dashboard.html",
                   "renderer/shaders/mesh.vert", "renderer/joint_maps/cesiumman.json", "study/static/survey.js",
                   "study/migrations/env.py"):
        assert (purelib / wanted).is_file(), wanted
    out = subprocess.run([str(installed["python"]), "-c", "import study.app, renderer; print(study.app.TEMPLATES,"
                          " renderer.__file__)"], cwd=installed["cwd"], env=installed["env"],
                         capture_output=True, text=True, check=True)
    assert str(purelib) in out.stdout and str(ROOT) not in out.stdout


def test_installed_render_check(installed):
    out = run_installed(installed, "render", "check", timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_installed_demo_runs_end_to_end(installed):
    out = run_installed(installed, "demo", "--participants", "4", "--simulate", "--no-serve", "--dir", "demo",
                        timeout=900)   # a hang guard, as in test_demo.py: at load ~7 this demo took over 600 s
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    demo = installed["cwd"] / "demo"
    assert list(demo.rglob("*.mp4")), "the installed demo rendered no video"
    assert list(demo.rglob("report.html")), "the installed demo wrote no analysis report"
    # seed 0's four simulated answers are all "dissimilar": no model, and the demo says so and goes on
    assert "model: not trained (every labelled pair is dissimilar)" in out.stdout, out.stdout[-3000:]
    assert list(demo.rglob("newcomer_personalized.bvh")), "the installed demo synthesized no gait"
    # MakeHuman's data is not part of the package: without it the demo says so and draws capsule figures
    assert "avatars: capsule figures (a MakeHuman body needs MakeHuman's data" in out.stdout, out.stdout[-3000:]
