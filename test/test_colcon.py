"""ROS-install compatibility: ``colcon build`` of the package, and its executables run.

On a full ROS install (apt Jazzy) the package must build with ``colcon build`` and run with
``ros2 run origami_arm_vs <node>`` (doc/design.md §6). Here colcon-common-extensions and
ros-jazzy-ament-package from PyPI (requirements.txt) build it into a temporary workspace —
both a plain and a ``--symlink-install`` build (the ``[install]`` and ``[develop]`` sections of
setup.cfg) — and the test checks the isolated install prefix ``install/origami_arm_vs``:

* every console script of setup.py's entry points — the four nodes plus origami_arm_vs_launch and
  origami_arm_vs_scenario — is an executable in ``lib/origami_arm_vs/`` (where ``ros2 run`` looks);
* the package is in the ament index (``share/ament_index/resource_index/packages/origami_arm_vs``)
  and ``share/origami_arm_vs/`` holds package.xml, config/params.yaml and every msg_defs/*.msg;
* colcon's ``setup.bash`` sets exactly the PYTHONPATH / AMENT_PREFIX_PATH the test then uses;
* each node executable, run with ``--ros-args --params-file <installed params.yaml>`` on loopback
  in a private domain with that environment, imports the *installed* package, joins the ROS graph,
  is alive after ~3 s and exits 0 on SIGINT; ``origami_arm_vs_launch --help`` and
  ``origami_arm_vs_scenario --help`` exit 0.

colcon is looked up next to ``sys.executable``. Without it the test skips — except under CI,
where it fails.
"""
from __future__ import annotations

import configparser
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import rclpy  # CI must never skip these tests silently

from rclpy.context import Context  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "origami_arm_vs"
#: Started together by the run test (camera_capture and tendon_driver need a device or port).
NODES = ("arm_simulator", "arc_fitter", "reference_generator", "servo_controller", "marker_tracker",
         "reference_tool")
EXECUTABLES = NODES + ("camera_capture", "tendon_driver")
TOOLS = ("origami_arm_vs_launch", "origami_arm_vs_scenario", "origami_arm_vs_emulator")
from rosgraph import claim_domain  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: This module's private ROS domain (rosgraph.claim_domain: no other test process holds it).
DOMAIN = claim_domain()
BUILD_TIMEOUT_S = 300
RUN_S = 3.0


def _colcon() -> str:
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent))
    missing = None
    if colcon is None:
        missing = f"colcon is not installed next to {sys.executable} (pip install colcon-common-extensions)"
    else:
        probe = subprocess.run([sys.executable, "-c", "import ament_package"], capture_output=True, timeout=60)
        if probe.returncode != 0:
            missing = "ament_package is not importable (pip install ros-jazzy-ament-package)"
    if missing:
        if os.environ.get("CI"):
            pytest.fail(missing + " — required under CI")
        pytest.skip(missing)
    return colcon


def _tail(text: str, n: int = 60) -> str:
    return "\n".join(text.splitlines()[-n:])


class Workspace:
    """One colcon build of the repository into a temporary workspace."""

    def __init__(self, root: Path, symlink: bool):
        self.root = root
        self.symlink = symlink
        self.install = root / "install"
        self.prefix = self.install / PACKAGE
        self.lib = self.prefix / "lib" / PACKAGE
        self.share = self.prefix / "share" / PACKAGE
        self.build_log = ""
        self.build_s = 0.0

    def build(self, colcon: str) -> None:
        env = dict(os.environ, COLCON_HOME=str(self.root / "colcon_home"), PYTHONDONTWRITEBYTECODE="1")
        cmd = [colcon, "--log-base", str(self.root / "log"), "build", "--base-paths", str(REPO),
               "--build-base", str(self.root / "build"), "--install-base", str(self.install),
               "--event-handlers", "console_direct+", "desktop_notification-"]
        if self.symlink:
            cmd.append("--symlink-install")
        t0 = time.monotonic()
        try:
            res = subprocess.run(cmd, cwd=str(self.root), env=env, stdin=subprocess.DEVNULL, capture_output=True,
                                 text=True, timeout=BUILD_TIMEOUT_S, start_new_session=True)
        except subprocess.TimeoutExpired as exc:
            pytest.fail(f"colcon build took more than {BUILD_TIMEOUT_S} s:\n{_tail(str(exc.stdout or ''))}")
        self.build_s = time.monotonic() - t0
        self.build_log = res.stdout + res.stderr
        assert res.returncode == 0, f"colcon build failed ({res.returncode}):\n{_tail(self.build_log)}"

    def site_packages(self) -> Path:
        found = sorted((self.prefix / "lib").glob("python3*/site-packages"))
        assert len(found) == 1, f"expected one lib/python3*/site-packages under {self.prefix}, found {found}"
        return found[0]

    def python_path(self) -> list[Path]:
        """What colcon's setup puts on PYTHONPATH: the installed site-packages, and for a symlink
        (develop) install the build directory in front of it."""
        paths = [self.site_packages()]
        if self.symlink:
            paths.insert(0, self.root / "build" / PACKAGE)
        return paths

    def env(self) -> dict:
        """The environment colcon's setup.bash gives, on loopback in this module's private domain;
        nothing of the source checkout on PYTHONPATH, ROS logs inside the workspace."""
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "ROS_STATIC_PEERS")}
        env.update(PYTHONPATH=os.pathsep.join(str(p) for p in self.python_path()), AMENT_PREFIX_PATH=str(self.prefix),
                   ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   ROS_LOG_DIR=str(self.root / "ros_log"), PYTHONUNBUFFERED="1",
                   RCUTILS_LOGGING_BUFFERED_STREAM="0", PYTHONDONTWRITEBYTECODE="1")
        return env


@pytest.fixture(scope="module", params=["install", "symlink-install"])
def workspace(request, tmp_path_factory):
    colcon = _colcon()
    before = {p.name for p in REPO.iterdir()}
    ws = Workspace(tmp_path_factory.mktemp(f"colcon_{request.param}"), request.param == "symlink-install")
    ws.build(colcon)
    created = sorted({p.name for p in REPO.iterdir()} - before)
    assert not [n for n in created if n in ("build", "install", "log") or n.endswith(".egg-info")], \
        f"colcon build wrote {created} into the source tree"
    print(f"colcon build ({request.param}): {ws.build_s:.1f} s")
    return ws


def test_setup_cfg_puts_scripts_in_lib_package():
    cfg = configparser.ConfigParser()
    cfg.read(REPO / "setup.cfg")
    assert cfg.get("develop", "script_dir") == f"$base/lib/{PACKAGE}"
    assert cfg.get("install", "install_scripts") == f"$base/lib/{PACKAGE}"
    assert (REPO / "resource" / PACKAGE).is_file(), "the ament index marker resource/origami_arm_vs is missing"


def test_console_scripts_land_in_lib_package(workspace):
    entry_points = sorted(workspace.site_packages().parent.parent.glob("**/entry_points.txt"))
    if not entry_points:  # --symlink-install: the egg-info stays in the build directory
        entry_points = sorted((workspace.root / "build" / PACKAGE).glob("*.egg-info/entry_points.txt"))
    assert entry_points, "no entry_points.txt from the build"
    ep = configparser.ConfigParser()
    ep.read(entry_points[0])
    scripts = set(ep["console_scripts"])
    assert set(EXECUTABLES + TOOLS) <= scripts, \
        f"setup.py's console_scripts {sorted(scripts)} lack some of {EXECUTABLES + TOOLS}"
    for name in ("params.yaml", "external.yaml", "fastdds.xml", "fastdds_localhost.xml"):
        assert (workspace.share / "config" / name).is_file(), f"config/{name} is not installed"
    assert workspace.lib.is_dir(), f"{workspace.lib} does not exist:\n{_tail(workspace.build_log)}"
    for name in sorted(scripts):
        exe = workspace.lib / name
        assert exe.is_file() and os.access(exe, os.X_OK), f"{name} is not an executable in {workspace.lib}"
    bin_dir = workspace.prefix / "bin"
    assert not any((bin_dir / n).exists() for n in scripts), "console scripts went to bin/, not lib/origami_arm_vs/"


def test_ament_index_and_share_files(workspace):
    assert (workspace.prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    assert (workspace.share / "package.xml").is_file()
    assert (workspace.share / "config" / "params.yaml").is_file()
    want = sorted(p.name for p in (REPO / "msg_defs").glob("*.msg"))
    got = sorted(p.name for p in (workspace.share / "msg_defs").glob("*.msg"))
    assert want and got == want


def test_reference_tool_page_is_installed(workspace):
    """The page the reference tool serves is package data: it must be in the install, not only in git."""
    res = subprocess.run([sys.executable, "-c", "from origami_arm_vs.tool.server import load_assets, ASSET_DIR; "
                          "print(ASSET_DIR); print(sum(len(b) for b, _ in load_assets().values()))"],
                         cwd=str(workspace.root), env=workspace.env(), capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    where, size = res.stdout.split()
    if not workspace.symlink:
        assert workspace.prefix in Path(where).parents, where
    assert int(size) > 1000


def test_colcon_setup_sets_the_environment_the_test_uses(workspace):
    bash = shutil.which("bash")
    if bash is None:
        pytest.skip("no bash to source install/setup.bash with")
    res = subprocess.run([bash, "-c", f'source "{workspace.install}/setup.bash" && env -0'],
                         env={"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(workspace.root)},
                         capture_output=True, timeout=60, start_new_session=True)
    assert res.returncode == 0, res.stderr.decode(errors="replace")
    sourced = dict(kv.split("=", 1) for kv in res.stdout.decode().split("\0") if "=" in kv)
    assert [Path(p) for p in sourced["PYTHONPATH"].split(os.pathsep) if p] == workspace.python_path()
    assert [Path(p) for p in sourced["AMENT_PREFIX_PATH"].split(os.pathsep) if p] == [workspace.prefix]


def test_installed_package_is_used(workspace):
    """The executables import the installed copy and find its msg_defs through the ament prefix."""
    res = subprocess.run(
        [sys.executable, "-c", "import origami_arm_vs.codec as c; print(c.__file__); print(c.default_directory())"],
        cwd=str(workspace.root), env=workspace.env(), capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    module_file, msg_dir = (Path(x) for x in res.stdout.split())
    if workspace.symlink:  # the build directory links back to the sources
        assert module_file.resolve() == (REPO / PACKAGE / "codec.py").resolve()
    else:
        assert workspace.prefix in module_file.parents, f"imported {module_file}, not the installed copy"
        assert msg_dir == workspace.share / "msg_defs", msg_dir


@pytest.mark.parametrize("tool", TOOLS)
def test_tools_help(workspace, tool):
    res = subprocess.run([str(workspace.lib / tool), "--help"], cwd=str(workspace.root), env=workspace.env(),
                         stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60, start_new_session=True)
    assert res.returncode == 0, f"{tool} --help exited {res.returncode}:\n{res.stdout}\n{res.stderr}"
    assert "usage" in res.stdout.lower()


def _stop(proc: subprocess.Popen) -> int:
    """SIGINT to the process group, wait, then SIGKILL; returns the exit code."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    if proc.poll() is None:
        proc.kill()
    return proc.wait(timeout=5.0)


def test_node_executables_run_and_stop_cleanly(workspace):
    """The installed node executables start together, join the ROS graph, live ~3 s and exit 0
    on SIGINT (common.spin returns 0 on Ctrl-C)."""
    env = workspace.env()
    params = workspace.share / "config" / "params.yaml"
    procs, logs = {}, {}
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN, signal_handler_options=SignalHandlerOptions.NO)
    probe = None
    try:
        for name in NODES:
            logs[name] = open(workspace.root / f"{name}.log", "w+b")
            procs[name] = subprocess.Popen([str(workspace.lib / name), "--ros-args", "--params-file", str(params)],
                                           cwd=str(workspace.root), env=env, stdin=subprocess.DEVNULL,
                                           stdout=logs[name], stderr=subprocess.STDOUT, start_new_session=True)
        probe = rclpy.create_node("colcon_probe", context=ctx)

        def read(name):
            logs[name].flush()
            return (workspace.root / f"{name}.log").read_text(errors="replace")

        deadline = time.monotonic() + 20.0
        seen: set = set()
        for _ in range(2000):  # bounded: ~20 s at most
            seen = set(probe.get_node_names()) & set(NODES)
            dead = [n for n, p in procs.items() if p.poll() is not None]
            assert not dead, "\n".join(f"{n} exited {procs[n].returncode}:\n{read(n)}" for n in dead)
            if seen == set(NODES) or time.monotonic() > deadline:
                break
            time.sleep(0.01)
        assert seen == set(NODES), f"only {sorted(seen)} of {NODES} joined the ROS graph"
        time.sleep(RUN_S)
        for name, proc in procs.items():
            assert proc.poll() is None, f"{name} exited {proc.returncode} within {RUN_S} s:\n{read(name)}"
        codes = {name: _stop(proc) for name, proc in procs.items()}
        for name, rc in codes.items():
            log = read(name)
            assert rc == 0, f"{name} exited {rc} on SIGINT:\n{log}"
            assert "Traceback" not in log, f"{name} logged a traceback:\n{log}"
    finally:
        for proc in procs.values():
            _stop(proc)
        for fh in logs.values():
            fh.close()
        if probe is not None:
            probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
