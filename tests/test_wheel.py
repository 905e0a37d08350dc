"""The package as a user installs it: build the wheel, install it (not editable) into a fresh venv
and run the README's library and Predictor examples there, outside the checkout, loading the
shipped SDD model by name from a local HTTP server (then again with the server stopped)."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

import helpers

ROOT = Path(__file__).resolve().parents[1]


def readme_example(heading: str = "## As a library") -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split(heading, 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.mark.slow
def test_wheel_installs_and_runs_the_readme_example(tmp_path, data_root):
    run = lambda *cmd, **kw: subprocess.run(cmd, capture_output=True, text=True, **kw)
    src = tmp_path / "src"        # build from a copy: setuptools writes build/ beside the sources
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv*", "build", "runs", "checkpoints", "results", "*.egg-info", "__pycache__"))
    r = run(sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
            "-w", str(tmp_path / "dist"), str(src))
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = (tmp_path / "dist").glob("dpiu_jax-*.whl")
    names = zipfile.ZipFile(whl).namelist()
    assert "dpiu_jax/py.typed" in names and "dpiu_jax/configs/sdd.py" in names
    assert "dpiu_jax/data/sources.py" in names
    assert not any(n.startswith(("tests/", "checkpoints/", "configs/")) for n in names)

    venv = tmp_path / "venv"
    r = run(getattr(sys, "_base_executable", sys.executable), "-m", "venv", str(venv))
    assert r.returncode == 0, r.stderr
    py = venv / "bin" / "python"
    r = run(str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(whl))
    assert r.returncode == 0, r.stderr[-2000:]
    # the dependencies come from this test's environment (no download); a path added by a .pth
    # in the fresh venv is searched after its own site-packages, and .pth files there (the
    # checkout's editable install) are not run, so `dpiu_jax` is the installed wheel
    site = run(str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])").stdout.strip()
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    code = readme_example()
    assert code.count('load_checkpoint("sdd")') == 1 and code.count('"../shared/data"') == 1
    code = code.replace('"../shared/data"', repr(data_root))
    code = ("import dpiu_jax.model as _m, pathlib\n"
            f"assert not str(pathlib.Path(_m.__file__)).startswith({str(ROOT)!r}), _m.__file__\n"
            + code + "\nprint('ok', pred.traj.shape)\n")
    online = readme_example("## Forecast with a shipped model")
    assert online.count('Predictor.load("sdd")') == 1
    online += "\nprint('ok', out.traj.shape)\n"
    work = tmp_path / "elsewhere"
    work.mkdir()
    sdd = ROOT / "checkpoints" / "sdd"
    files = {f"/m/sdd/{f.relative_to(sdd).as_posix()}": f.read_bytes()
             for f in sdd.rglob("*") if f.is_file()}
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"),
           "DPIU_JAX_CACHE": str(tmp_path / "jax-cache")}
    with helpers.local_server(files) as srv:
        env["DPIU_MODELS_URL"] = srv.url + "/m"
        r = run(str(py), "-c", online, cwd=work, env=env)     # first use: fetched, then loaded
        assert r.returncode == 0, r.stderr[-3000:]
        assert "ok (3, 20, 12, 2)" in r.stdout
        assert len(srv.log) == len(files)               # fetched once, every file
        r = run(str(py), "-c", code, cwd=work, env=env)
        assert r.returncode == 0, r.stderr[-3000:]
        assert "ok (512, 20, 12, 2)" in r.stdout
        assert len(srv.log) == len(files)               # the cache served it
    r = run(str(py), "-c", online, cwd=work, env=env)     # the server is gone: the cache serves
    assert r.returncode == 0, r.stderr[-3000:]
    assert "ok (3, 20, 12, 2)" in r.stdout

    for script in ("dpiu-train", "dpiu-evaluate", "dpiu-predict"):
        r = run(str(venv / "bin" / script), "--help", cwd=work)
        assert r.returncode == 0 and "usage:" in r.stdout, (script, r.stderr[-1000:])
    # the wheel finds its own dataset configs (no checkout on the path)
    r = run(str(py), "-c", "from dpiu_jax.cli import load_config; print(load_config('zara1').name)", cwd=work)
    assert r.returncode == 0 and r.stdout.strip() == "zara1", r.stderr[-1000:]
