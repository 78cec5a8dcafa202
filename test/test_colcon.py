"""ROS-install compatibility: ``colcon build`` of the two packages, and their executables run.

On a full ROS install (apt Jazzy) both packages — origami_arm_vs (ament_python, the repository
root) and its interface package origami_arm_vs_msgs (ament_cmake, ``msg_defs/``) — must build with
``colcon build`` and run with ``ros2 run origami_arm_vs <node>`` (doc/design.md §6,
doc/messages.md). Here colcon and the ament/rosidl wheels from PyPI (requirements.txt; the venv is
the underlay, as ``make venv`` prepares it) build both into a temporary workspace — a plain and a
``--symlink-install`` build (the ``[install]`` and ``[develop]`` sections of setup.cfg) — and the
test checks the isolated install prefixes ``install/origami_arm_vs`` and
``install/origami_arm_vs_msgs``:

* every console script of setup.py's entry points — the four nodes plus origami_arm_vs_launch and
  origami_arm_vs_scenario — is an executable in ``lib/origami_arm_vs/`` (where ``ros2 run`` looks);
* both packages are in the ament index, ``share/origami_arm_vs/`` holds package.xml and
  config/params.yaml, ``share/origami_arm_vs_msgs/msg/`` every msg_defs/msg/*.msg, and the
  interface package is registered as ``rosidl_interfaces``;
* colcon's ``setup.bash`` sets exactly the PYTHONPATH / AMENT_PREFIX_PATH the test then uses;
* the installed (not the venv's) ``origami_arm_vs_msgs`` imports with its C type support;
* each node executable, run with ``--ros-args --params-file <installed params.yaml>`` on loopback
  in a private domain with that environment, imports the *installed* package, joins the ROS graph
  with its topics typed ``origami_arm_vs_msgs/msg/*``, is alive after ~3 s and exits 0 on SIGINT;
  ``origami_arm_vs_launch --help`` and ``origami_arm_vs_scenario --help`` exit 0.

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



REPO = Path(__file__).resolve().parents[1]
PACKAGE = "origami_arm_vs"
MSGS = "origami_arm_vs_msgs"
#: The package's own topics and their types, as the running nodes must advertise them.
TYPED_TOPICS = {"/features": "Features", "/reference": "Reference", "/desired_shape": "DesiredShape",
                "/controller_state": "ControllerState", "/markers": "MarkerPoses", "/arcs": "ModuleArcs",
                "/goal_status": "GoalStatus", "/obstacles": "Obstacles", "/tip_offset_status": "TipOffsetStatus"}
#: Started together by the run test (camera_capture and tendon_driver need a device or port).
NODES = ("arm_simulator", "arc_fitter", "reference_generator", "servo_controller", "marker_tracker",
         "reference_tool")
EXECUTABLES = NODES + ("camera_capture", "tendon_driver")
TOOLS = ("origami_arm_vs_launch", "origami_arm_vs_scenario", "origami_arm_vs_emulator")
from rosgraph import Observer, claim_domain  # noqa: E402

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
        self.msgs_prefix = self.install / MSGS
        self.lib = self.prefix / "lib" / PACKAGE
        self.share = self.prefix / "share" / PACKAGE
        self.build_log = ""
        self.build_s = 0.0

    def start(self, colcon: str) -> None:
        """Start the build in the background (:meth:`wait` collects it)."""
        env = dict(os.environ, COLCON_HOME=str(self.root / "colcon_home"), PYTHONDONTWRITEBYTECODE="1")
        # Without an apt ROS underlay the venv is one (the wheels' share/, lib/, include/).
        env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
        env.setdefault("CMAKE_PREFIX_PATH", sys.prefix)
        env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
        # The repository root is a package, so colcon does not look below it: msg_defs/ is named.
        cmd = [colcon, "--log-base", str(self.root / "log"), "build", "--base-paths", str(REPO), str(REPO / "msg_defs"),
               "--build-base", str(self.root / "build"), "--install-base", str(self.install),
               "--event-handlers", "console_direct+", "desktop_notification-"]
        if self.symlink:
            cmd.append("--symlink-install")
        cmd += ["--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"]
        self._t0 = time.monotonic()
        self._out = open(self.root / "colcon_build.log", "w+")
        self._proc = subprocess.Popen(cmd, cwd=str(self.root), env=env, stdin=subprocess.DEVNULL, stdout=self._out,
                                      stderr=subprocess.STDOUT, text=True, start_new_session=True)

    def wait(self) -> None:
        try:
            rc = self._proc.wait(timeout=max(1.0, BUILD_TIMEOUT_S - (time.monotonic() - self._t0)))
        except subprocess.TimeoutExpired:
            os.killpg(self._proc.pid, signal.SIGKILL)
            self._proc.wait()
            rc = None
        self.build_s = time.monotonic() - self._t0
        self._out.seek(0)
        self.build_log = self._out.read()
        self._out.close()
        if rc is None:
            pytest.fail(f"colcon build took more than {BUILD_TIMEOUT_S} s:\n{_tail(self.build_log)}")
        assert rc == 0, f"colcon build failed ({rc}):\n{_tail(self.build_log)}"

    def site_packages(self) -> Path:
        found = sorted((self.prefix / "lib").glob("python3*/site-packages"))
        assert len(found) == 1, f"expected one lib/python3*/site-packages under {self.prefix}, found {found}"
        return found[0]

    def msgs_site_packages(self) -> Path:
        found = sorted((self.msgs_prefix / "lib").glob("python3*/site-packages"))
        assert len(found) == 1, f"expected one lib/python3*/site-packages under {self.msgs_prefix}, found {found}"
        return found[0]

    def python_path(self) -> list[Path]:
        """What colcon's setup puts on PYTHONPATH: the installed site-packages of origami_arm_vs
        (for a symlink (develop) install the build directory in front of it), then the message
        package's, which it depends on."""
        paths = [self.site_packages(), self.msgs_site_packages()]
        if self.symlink:
            paths.insert(0, self.root / "build" / PACKAGE)
        return paths

    def prefixes(self) -> list[Path]:
        """AMENT_PREFIX_PATH as colcon's setup sets it: the dependent package first."""
        return [self.prefix, self.msgs_prefix]

    def env(self) -> dict:
        """The environment colcon's setup.bash gives, on loopback in this module's private domain;
        nothing of the source checkout on PYTHONPATH, ROS logs inside the workspace."""
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "ROS_STATIC_PEERS")}
        # The message package's libraries (colcon's setup adds them to LD_LIBRARY_PATH as well).
        ld = [str(self.msgs_prefix / "lib")] + [p for p in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
        env.update(PYTHONPATH=os.pathsep.join(str(p) for p in self.python_path()),
                   AMENT_PREFIX_PATH=os.pathsep.join(str(p) for p in self.prefixes()),
                   LD_LIBRARY_PATH=os.pathsep.join(ld),
                   ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   ROS_LOG_DIR=str(self.root / "ros_log"), PYTHONUNBUFFERED="1",
                   RCUTILS_LOGGING_BUFFERED_STREAM="0", PYTHONDONTWRITEBYTECODE="1")
        return env


@pytest.fixture(scope="module")
def workspaces(tmp_path_factory):
    """Both builds, run at the same time: much of a colcon build is single-threaded (CMake's
    configure, the Python steps), so on 2 cores the pair takes little longer than one."""
    colcon = _colcon()
    before = {p.name for p in REPO.iterdir()}
    built = {kind: Workspace(tmp_path_factory.mktemp(f"colcon_{kind}"), kind == "symlink-install")
             for kind in ("install", "symlink-install")}
    for ws in built.values():
        ws.start(colcon)
    for ws in built.values():
        ws.wait()
    created = sorted({p.name for p in REPO.iterdir()} - before)
    assert not [n for n in created if n in ("build", "install", "log") or n.endswith(".egg-info")], \
        f"colcon build wrote {created} into the source tree"
    print("colcon builds, concurrently: " + ", ".join(f"{k} {ws.build_s:.1f} s" for k, ws in built.items()))
    return built


@pytest.fixture(scope="module", params=["install", "symlink-install"])
def workspace(request, workspaces):
    return workspaces[request.param]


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
    index = workspace.msgs_prefix / "share" / "ament_index" / "resource_index"
    assert (index / "packages" / MSGS).is_file()
    interfaces = (index / "rosidl_interfaces" / MSGS).read_text().split()
    want = sorted(p.name for p in (REPO / "msg_defs" / "msg").glob("*.msg"))
    got = sorted(p.name for p in (workspace.msgs_prefix / "share" / MSGS / "msg").glob("*.msg"))
    assert want and got == want
    assert sorted(f"msg/{n}" for n in want) == sorted(i for i in interfaces if i.endswith(".msg"))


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
    def ours(var):
        """The workspace's entries of ``var``, which must come before the underlay's: setup.bash
        also sources the prefixes the workspace was built on (/opt/ros/jazzy on a ROS install;
        here the venv, which ``make venv`` made a colcon prefix)."""
        paths = [Path(p) for p in sourced.get(var, "").split(os.pathsep) if p]
        mine = [p for p in paths if workspace.root in (p, *p.parents)]
        assert paths[:len(mine)] == mine, (var, paths)
        return mine
    assert ours("PYTHONPATH") == workspace.python_path()
    assert ours("AMENT_PREFIX_PATH") == workspace.prefixes()
    assert workspace.msgs_prefix / "lib" in ours("LD_LIBRARY_PATH")


def test_installed_packages_are_used(workspace):
    """The executables import the installed origami_arm_vs and the workspace's message package
    (not the copy ``make venv`` built into the venv), whose C type support loads."""
    code = ("import origami_arm_vs.messages as m, origami_arm_vs_msgs.msg as msg; "
            "from rclpy.type_support import check_for_type_support; "
            "check_for_type_support(msg.Features); print(m.__file__); print(msg.__file__)")
    res = subprocess.run([sys.executable, "-c", code], cwd=str(workspace.root), env=workspace.env(),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    module_file, msgs_file = (Path(x) for x in res.stdout.split())
    if workspace.symlink:  # the build directory links back to the sources
        assert module_file.resolve() == (REPO / PACKAGE / "messages.py").resolve()
    else:
        assert workspace.prefix in module_file.parents, f"imported {module_file}, not the installed copy"
    assert workspace.msgs_prefix in msgs_file.parents, f"imported {msgs_file}, not the workspace's {MSGS}"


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
    obs = probe = None
    try:
        for name in NODES:
            logs[name] = open(workspace.root / f"{name}.log", "w+b")
            procs[name] = subprocess.Popen([str(workspace.lib / name), "--ros-args", "--params-file", str(params)],
                                           cwd=str(workspace.root), env=env, stdin=subprocess.DEVNULL,
                                           stdout=logs[name], stderr=subprocess.STDOUT, start_new_session=True)
        obs = Observer(DOMAIN, "colcon_probe")
        probe = obs.node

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
        types: dict = {}
        for _ in range(500):  # bounded: ~5 s at most; every typed topic is created at start-up
            types = {name: t for name, t in probe.get_topic_names_and_types() if name in TYPED_TOPICS}
            if len(types) == len(TYPED_TOPICS):
                break
            time.sleep(0.01)
        assert types == {name: [f"{MSGS}/msg/{t}"] for name, t in TYPED_TOPICS.items()}, types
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
        if obs is not None:
            obs.close()
