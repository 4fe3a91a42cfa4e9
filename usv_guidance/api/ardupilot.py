"""Real ArduPilot Rover SITL (motorboat) as a context manager, for tests and scripts.

:func:`ardupilot_sitl` runs ArduPilot's ``start-boat`` launcher (the ``ardurover`` SITL binary
with the motorboat model and the stock rover + motorboat parameter files) in its own ``-I``
instance and scratch directory, with the project's ``sitl/boat.parm`` on top, waits until its
first MAVLink port (SERIAL0, TCP) accepts connections and yields a :class:`RunningSitl` with
the connection strings. On exit, also when the body raises, the SITL's process group is killed.

Which ``start-boat`` runs: the path given by the caller, else the environment variable
``USV_GUIDANCE_ARDUPILOT_SITL`` (the launcher itself or the folder holding it).

SITL blocks on SERIAL0 until a client is connected there (and again after that client leaves),
so whoever drives the boat connects to :attr:`RunningSitl.url`; SERIAL1/2 are extra links.
:func:`scenario_home` is where a scenario's boat boots (its start, facing its first goal).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import UsvGuidanceError
from ..geo import ned_to_latlon
from ..planner.geometry import bearing_deg
from ..scenario import DEFAULT_ORIGIN, Scenario

__all__ = ["ENV_VAR", "BOAT_PARM", "DEFAULT_HOME", "ArduPilotSitlError", "RunningSitl",
           "ardupilot_sitl", "find_start_boat", "free_instance", "instance_is_free",
           "scenario_home", "serial_port"]

ENV_VAR = "USV_GUIDANCE_ARDUPILOT_SITL"
# The project's parameters for the motorboat (calm water, firmware WP_SPEED/WP_RADIUS, no RC).
BOAT_PARM = Path(__file__).resolve().parents[2] / "sitl" / "boat.parm"
DEFAULT_HOME = (-35.363262, 149.165237, 584.0, 0.0)  # ArduPilot's CMAC, facing north
_SERIAL_OFFSETS = (0, 2, 3)  # SERIAL0..2: tcp 5760, 5762, 5763 (+10 per instance)
_BASE_PORT = 5760
_MAX_INSTANCE = 255  # SITL keeps -I in a byte: -I 400 listens on 5760 + 10*(400 % 256)


class ArduPilotSitlError(UsvGuidanceError):
    """The real SITL cannot be found, started, or did not come up."""


def serial_port(instance: int, serial: int = 0) -> int:
    """TCP port of SERIAL0/1/2 of SITL instance ``instance`` (ArduPilot's -I adds 10 each)."""
    return _BASE_PORT + _SERIAL_OFFSETS[serial] + 10 * instance


@dataclass(frozen=True)
class RunningSitl:
    """A started SITL: where to connect and where its files are."""

    instance: int
    speedup: float
    home: tuple[float, float, float, float]
    workdir: Path
    log_path: Path
    pid: int

    @property
    def url(self) -> str:
        """SERIAL0, the link SITL waits for: connect the autopilot's driver here."""
        return self.serial_url(0)

    def serial_url(self, serial: int) -> str:
        return f"tcp:127.0.0.1:{serial_port(self.instance, serial)}"

    @property
    def urls(self) -> tuple[str, str, str]:
        return self.serial_url(0), self.serial_url(1), self.serial_url(2)

    def log_tail(self, chars: int = 2000) -> str:
        """The end of the SITL's stdout/stderr (for failure messages)."""
        try:
            return self.log_path.read_text(errors="replace")[-chars:]
        except OSError:
            return ""


def find_start_boat(path: str | os.PathLike[str] | None = None) -> Path:
    """The ``start-boat`` launcher: ``path`` or $USV_GUIDANCE_ARDUPILOT_SITL (a file or its
    folder). Raises :class:`ArduPilotSitlError` naming what was looked for."""
    given = path if path is not None else os.environ.get(ENV_VAR)
    if not given:
        raise ArduPilotSitlError(f"no ArduPilot SITL given: pass its start-boat or set {ENV_VAR}")
    target = Path(given).expanduser()
    if target.is_dir():
        target = target / "start-boat"
    if not target.is_file() or not os.access(target, os.X_OK):
        raise ArduPilotSitlError(f"{target}: no executable start-boat there")
    return target


def instance_is_free(instance: int) -> bool:
    """True if none of the instance's TCP ports is taken on 127.0.0.1 (another SITL)."""
    for serial in range(len(_SERIAL_OFFSETS)):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", serial_port(instance, serial)))
            except OSError:
                return False
    return True


def free_instance(first: int = 100) -> int:
    """The first instance from ``first`` up whose TCP ports nobody holds."""
    for i in range(first, _MAX_INSTANCE + 1):
        if instance_is_free(i):
            return i
    raise ArduPilotSitlError(f"no free SITL instance in {first}..{_MAX_INSTANCE}")


def scenario_home(sc: Scenario) -> tuple[float, float, float, float]:
    """Where SITL boots for ``sc`` (its ``--home``): the scenario's origin moved to its start,
    facing the first goal."""
    o = sc.origin or DEFAULT_ORIGIN
    lat, lon = ned_to_latlon(sc.start[0], sc.start[1], o.lat, o.lon)
    d = sc.goals[0] - sc.start
    return float(lat), float(lon), float(o.alt), float(bearing_deg(d))


def _parse_home(home: Sequence[float]) -> tuple[float, float, float, float]:
    if len(home) != 4:
        raise ArduPilotSitlError(f"home needs LAT, LON, ALT, HEADING; got {tuple(home)}")
    lat, lon, alt, hdg = (float(v) for v in home)
    return lat, lon, alt, hdg


def _command(start_boat: Path, instance: int, speedup: float, home: str, workdir: Path,
             params: Sequence[Path], extra_args: Sequence[str]) -> list[str]:
    cmd = [str(start_boat), "-I", str(instance), "-S", f"{speedup:g}", "--home", home,
           "--workdir", str(workdir)]
    for p in params:
        cmd += ["--param", str(p)]
    return [*cmd, "--", *extra_args] if extra_args else cmd


def _wait_listening(proc: subprocess.Popen[bytes], port: int, timeout_s: float) -> bool:
    """Poll until ``port`` accepts a TCP connection; False if the process died or time ran out.
    The probe connection is closed at once (SITL then waits for the next client)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            return False
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.5):
            return True
        time.sleep(0.05)
    return False


def _kill_group(proc: subprocess.Popen[bytes], timeout_s: float = 10.0) -> None:
    """SIGTERM the SITL's process group, SIGKILL it if it lingers; reap the launcher."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout=timeout_s)
            return
        except subprocess.TimeoutExpired:
            continue


@contextlib.contextmanager
def ardupilot_sitl(start_boat: str | os.PathLike[str] | None = None, *, instance: int = 0,
                   speedup: float = 20.0, home: Sequence[float] = DEFAULT_HOME,
                   workdir: str | os.PathLike[str] | None = None,
                   params: Sequence[str | os.PathLike[str]] = (),
                   extra_args: Sequence[str] = (),
                   ready_timeout_s: float = 30.0) -> Iterator[RunningSitl]:
    """Start real SITL, yield it once SERIAL0 listens, kill it on exit.

    ``home`` is (lat, lon, alt m AMSL, heading deg): where the boat boots, which becomes home
    and the EKF origin once GPS has a fix. ``params`` are further parameter files after
    ``sitl/boat.parm`` (later files win); ``extra_args`` go to ``ardurover`` itself.
    ``workdir`` (default: a new temporary directory, removed afterwards) holds the eeprom,
    logs and ``sitl.log`` (the SITL's output). Raises :class:`ArduPilotSitlError` if the
    launcher is missing, the instance's ports are taken, or SITL does not listen in time.
    """
    launcher = find_start_boat(start_boat)
    if not 0 <= instance <= _MAX_INSTANCE:
        raise ArduPilotSitlError(f"instance {instance}: expected 0..{_MAX_INSTANCE}")
    if not 0 < speedup <= 1000:
        raise ArduPilotSitlError(f"speedup {speedup}: expected a number in (0, 1000]")
    where = _parse_home(home)
    files = [BOAT_PARM, *(Path(p) for p in params)]
    for f in files:
        if not f.is_file():
            raise ArduPilotSitlError(f"{f}: no such parameter file")
    if not instance_is_free(instance):
        raise ArduPilotSitlError(
            f"SITL instance {instance}: TCP port {serial_port(instance)}+ already in use")
    with contextlib.ExitStack() as stack:
        if workdir is None:
            workdir = stack.enter_context(tempfile.TemporaryDirectory(prefix="ardurover-"))
        wd = Path(workdir)
        wd.mkdir(parents=True, exist_ok=True)
        home_arg = "{:.8f},{:.8f},{:.2f},{:.1f}".format(*where)
        log_path = wd / "sitl.log"
        log = stack.enter_context(open(log_path, "wb"))
        proc = subprocess.Popen(
            _command(launcher, instance, speedup, home_arg, wd, files, extra_args),
            cwd=wd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True)  # its own process group: killed whole, never orphaned
        stack.callback(_kill_group, proc)
        sitl = RunningSitl(instance, float(speedup), where, wd, log_path, proc.pid)
        if not _wait_listening(proc, serial_port(instance), ready_timeout_s):
            state = "exited" if proc.poll() is not None else "is not listening"
            raise ArduPilotSitlError(
                f"SITL instance {instance} {state} after {ready_timeout_s:g} s "
                f"(port {serial_port(instance)}); its output ends:\n{sitl.log_tail()}")
        yield sitl
