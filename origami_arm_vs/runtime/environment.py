"""The environment of a launch's children: DDS discovery range, domain, Fast DDS profile, config files.

:func:`build_env` gives the children their environment and the notes the launcher prints about it
(doc/design.md §6); :func:`config_file` finds ``config/<name>`` in a source checkout or the
installed share directory; :func:`resolve_params` lays the user's parameter files over the
package's; :func:`tool_url` reads the reference tool's address from them, :func:`n_modules` the
arm's module count, and :func:`modules_overlay` writes the file that sets it for every node. No
ROS is needed.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Optional

from origami_arm_vs.runtime.profiles import LOCALHOST_PROFILES, PACKAGE, LaunchError

DOMAIN_ID_MAX = 232          #: largest ROS_DOMAIN_ID valid with the default DDS port mapping


def tool_url(params) -> str:
    """The reference tool's page address as the params file(s) set it (later files win; the node
    logs the address it got)."""
    import yaml

    from origami_arm_vs.parameters import parameter
    from origami_arm_vs.tool.server import TOOL_PARAMETERS

    p = {name: parameter(TOOL_PARAMETERS, name).default for name in ("address", "http_port")}
    for path in ([params] if isinstance(params, (str, Path)) else params):
        try:
            sect = (yaml.safe_load(Path(path).read_text()) or {}).get("reference_tool", {}) or {}
            p.update(sect.get("ros__parameters", {}) or {})
        except (OSError, yaml.YAMLError, AttributeError):
            continue
    address, port = str(p["address"]), int(p["http_port"])
    host = "127.0.0.1" if address in ("0.0.0.0", "") else (f"[{address}]" if ":" in address else address)
    return f"http://{host}:{port}/" if port else "(a free port: see the reference_tool log line)"


FASTDDS_KEY = "FASTRTPS_DEFAULT_PROFILES_FILE"   #: the variable rmw_fastrtps on Jazzy reads (not FASTDDS_...)


def _fastdds_profile(env: dict) -> str:
    """Point Fast DDS at the package's participant profile unless the user chose one.

    The default 512 KiB shared-memory segment cannot hold one 1280x720 image, so images went over
    fragmented UDP and best-effort subscribers lost most of them (README "Images over DDS").
    ``fastdds_localhost.xml`` (discovery range LOCALHOST) also keeps UDP on 127.0.0.1."""
    if env.get(FASTDDS_KEY):
        return f"{FASTDDS_KEY}={env[FASTDDS_KEY]} (set by you; kept)"
    rmw = env.get("RMW_IMPLEMENTATION", "")
    if rmw and rmw != "rmw_fastrtps_cpp":
        return f"RMW_IMPLEMENTATION={rmw}: no Fast DDS profile set"
    local = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "") == "LOCALHOST"
    path, tried = config_file("fastdds_localhost.xml" if local else "fastdds.xml")
    if path is None:
        return f"no Fast DDS profile found (tried {'; '.join(tried)}): large images may be dropped"
    env[FASTDDS_KEY] = str(path)
    return f"{FASTDDS_KEY}={path}"


def build_env(profile: str, base_env: Mapping[str, str],
              domain_id: Optional[int] = None) -> tuple[dict, list[str]]:
    """The children's environment and the notes to print about it.

    ``sim`` and ``hil`` get ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless it is already set
    (kept as it is); ``domain_id`` becomes ``ROS_DOMAIN_ID``. Python output is unbuffered, so
    node lines arrive as they are written."""
    env = dict(base_env)
    notes = []
    key = "ROS_AUTOMATIC_DISCOVERY_RANGE"
    current = env.get(key, "")
    if profile in LOCALHOST_PROFILES:
        if current:
            notes.append(f"{key}={current} (set by you; kept)")
        else:
            env[key] = "LOCALHOST"
            notes.append(f"{key}=LOCALHOST (default for the {profile} profile; "
                         "set it to override)")
    elif current:
        notes.append(f"{key}={current}")
    else:
        notes.append(f"{key} not set: DDS discovery uses its default range (SUBNET)")
    if domain_id is not None:
        if not 0 <= int(domain_id) <= DOMAIN_ID_MAX:
            raise LaunchError(f"--domain-id must be 0..{DOMAIN_ID_MAX}, got {domain_id}")
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
        notes.append(f"ROS_DOMAIN_ID={int(domain_id)}")
    elif env.get("ROS_DOMAIN_ID"):
        notes.append(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} (from your environment)")
    else:
        notes.append("ROS_DOMAIN_ID not set (domain 0)")
    notes.append(_fastdds_profile(env))
    env["PYTHONUNBUFFERED"] = "1"
    # A source checkout run as `python -m origami_arm_vs.runtime.launch` from its top directory: let the
    # children find the package wherever their working directory is.
    root = str(Path(__file__).resolve().parents[2])
    if (Path(root) / "setup.py").is_file():
        paths = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
        if root not in paths:
            env["PYTHONPATH"] = os.pathsep.join([root] + paths)
    return env, notes


def config_file(name: str) -> tuple[Optional[Path], list[str]]:
    """``config/<name>`` of a source checkout, else of the installed share directory; the paths tried."""
    source = Path(__file__).resolve().parents[2] / "config" / name
    if source.is_file():
        return source, [str(source)]
    tried = [str(source)]
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(PACKAGE)) / "config" / name
        if share.is_file():
            return share, tried + [str(share)]
        tried.append(str(share))
    except Exception:  # not importable, or the package is not in the ament index
        tried.append("ament_index share directory (not found)")
    return None, tried


def default_params() -> Path:
    """config/params.yaml of a source checkout, else of the installed share directory."""
    path, tried = config_file("params.yaml")
    if path is None:
        raise LaunchError("no params file found (tried " + "; ".join(tried) + "); pass --params FILE")
    return path


def resolve_params(paths) -> list[Path]:
    """The package defaults, then each ``--params`` file on top (later files win, as
    ``--params-file`` given twice does in ROS)."""
    if paths is None or isinstance(paths, (str, Path)):
        paths = [] if paths is None else [paths]
    out = [default_params()]
    for path in paths:
        p = Path(path).expanduser()
        if not p.is_file():
            raise LaunchError(f"--params: no such file: {path}")
        if p.resolve() not in out:
            out.append(p.resolve())
    return out


def n_modules(params) -> int:
    """The arm's module count as the params file(s) set it for every node (``/**``; later files
    win), else the parameter's default: the one place the launcher reads it from (the emulator's
    channel count, 2 per module, follows it)."""
    import yaml

    from origami_arm_vs.parameters import N_MODULES

    n = N_MODULES.default
    for path in ([params] if isinstance(params, (str, Path)) else params):
        try:
            sect = (yaml.safe_load(Path(path).read_text()) or {}).get("/**", {}) or {}
            n = (sect.get("ros__parameters", {}) or {}).get("n_modules", n)
        except (OSError, yaml.YAMLError, AttributeError):
            continue
    return _module_count(n, "n_modules in the params files")


def _module_count(n, what: str) -> int:
    """``n`` if it is a module count N_MODULES allows, else a LaunchError naming ``what``."""
    from origami_arm_vs.parameters import N_MODULES

    if isinstance(n, bool) or not isinstance(n, int) or N_MODULES.problem(n):
        raise LaunchError(f"{what} must be an integer {N_MODULES.allowed_text()}, got {n!r}")
    return n


def modules_overlay(n: int, directory: Path) -> Path:
    """A params file setting ``n_modules`` for every node (``/**``), written in ``directory``:
    laid over the others, it is what ``--modules`` changes and nothing else."""
    n = _module_count(n, "--modules")
    path = Path(directory) / "modules.yaml"
    path.write_text(f"# written by origami_arm_vs_launch --modules {n}\n/**:\n  ros__parameters:\n"
                    f"    n_modules: {n}\n")
    return path
