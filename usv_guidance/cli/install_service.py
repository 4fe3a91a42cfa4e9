"""``usv-guidance install-service``: write the systemd unit that runs ``usv-guidance run`` on a
companion computer, unattended (docs/companion.md).

The unit restarts the service whenever it ends, except on a configuration error (exit 2: it
would fail again the same way), and stops it with SIGTERM (the service holds the boat and
closes its logs within a second). Config and logs follow the platform's conventions, named by
two environment variables that ``run`` and ``mission start`` also read: ``USV_GUIDANCE_CONFIG``
(default ``/etc/usv-guidance/config.yaml``, or ``$XDG_CONFIG_HOME/usv-guidance/config.yaml``
with ``--user``) and ``USV_GUIDANCE_LOG_DIR`` (``/var/log/usv-guidance``, or
``$XDG_STATE_HOME/usv-guidance``). Each start deletes run files older than ``--keep-days``
(each run writes its own .tlog and .events.jsonl, so old runs are what rotation removes); the
console goes to the journal, which rotates itself. Nothing is enabled: the command prints the
``systemctl`` lines to do it. Exit 0 when written, 2 on bad input.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

from ..errors import ConfigError
from ..mavlink.endpoint import parse_endpoint

__all__ = ["register", "main", "unit_text", "default_paths", "UNIT_NAME"]

UNIT_NAME = "usv-guidance.service"


def default_paths(user: bool, env: dict[str, str] | None = None) -> dict[str, Path]:
    """Where the unit, the config and the logs go: system-wide (/etc, /var/log) or, with
    ``user``, under the XDG base directories of the account."""
    env = dict(os.environ if env is None else env)
    if not user:
        return {"unit_dir": Path("/etc/systemd/system"),
                "config": Path("/etc/usv-guidance/config.yaml"),
                "log_dir": Path("/var/log/usv-guidance")}
    home = Path(env.get("HOME", "~")).expanduser()
    config_home = Path(env.get("XDG_CONFIG_HOME") or home / ".config")
    state_home = Path(env.get("XDG_STATE_HOME") or home / ".local" / "state")
    return {"unit_dir": config_home / "systemd" / "user",
            "config": config_home / "usv-guidance" / "config.yaml",
            "log_dir": state_home / "usv-guidance"}


def unit_text(*, executable: Path, connect: str, config: Path, log_dir: Path, keep_days: int,
              user: bool, extra: list[str]) -> str:
    """The unit file: ``usv-guidance run --connect ...`` with the config and log directory
    passed through the environment, restarted unless the configuration is bad."""
    cmd = shlex.join([str(executable), "run", "--connect", connect, *extra])
    prune = shlex.join(["find", str(log_dir), "-type", "f", "(", "-name", "*.tlog", "-o",
                        "-name", "*.events.jsonl", ")", "-mtime", f"+{keep_days}",
                        "-delete"])
    return "\n".join([
        "# Written by usv-guidance install-service (docs/companion.md)",
        "[Unit]",
        "Description=usv-guidance: APF/PSO guidance companion for ArduPilot Rover boats",
        "After=network-online.target",
        "Wants=network-online.target",
        "StartLimitIntervalSec=0",
        "",
        "[Service]",
        "Type=simple",
        f"Environment=USV_GUIDANCE_CONFIG={config}",
        f"Environment=USV_GUIDANCE_LOG_DIR={log_dir}",
        "Environment=PYTHONUNBUFFERED=1",
        f"ExecStartPre=/bin/mkdir -p {shlex.quote(str(log_dir))}",
        f"ExecStartPre=-/usr/bin/{prune}",
        f"ExecStart={cmd}",
        # the service exits only on a signal or a fatal configuration error (exit 2)
        "Restart=always",
        "RestartSec=5",
        "RestartPreventExitStatus=2",
        "KillSignal=SIGTERM",
        "TimeoutStopSec=15",
        "",
        "[Install]",
        f"WantedBy={'default.target' if user else 'multi-user.target'}",
        "",
    ])


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "install-service",
        help="write the systemd unit that runs `usv-guidance run` on a companion computer",
        description="Write usv-guidance.service (systemd) for `usv-guidance run --connect URL`: "
        "restarted unless its config is bad, config and logs in the platform's places "
        "(USV_GUIDANCE_CONFIG, USV_GUIDANCE_LOG_DIR), old run files pruned at each start. "
        "Prints the systemctl commands that enable it; enables nothing itself.",
    )
    p.add_argument("--connect", required=True, metavar="URL",
                   help="the autopilot link, e.g. /dev/ttyAMA0,921600 or udpin:0.0.0.0:14551")
    p.add_argument("--user", action="store_true",
                   help="a user unit (~/.config/systemd/user, XDG paths) instead of a system one")
    p.add_argument("--config", type=Path, default=None,
                   help="config file the unit uses (default: /etc/usv-guidance/config.yaml, "
                   "or the XDG one with --user)")
    p.add_argument("--log-dir", type=Path, default=None, metavar="DIR",
                   help="run files (default: /var/log/usv-guidance, or $XDG_STATE_HOME/...)")
    p.add_argument("--unit-dir", type=Path, default=None, metavar="DIR",
                   help="where to write the unit (default: /etc/systemd/system, or "
                   "~/.config/systemd/user with --user)")
    p.add_argument("--keep-days", type=int, default=14,
                   help="run files older than this are deleted at each start (default 14)")
    p.add_argument("--assist", action="store_true", help="run with --assist (AUTO-assist)")
    p.set_defaults(func=main)
    return p


def main(args: argparse.Namespace) -> int:
    parse_endpoint(args.connect, source="<cli>", key="--connect")
    if args.keep_days < 1:
        raise ConfigError("<cli>", "--keep-days", f"{args.keep_days}: expected >= 1")
    paths = default_paths(args.user)
    unit_dir = args.unit_dir or paths["unit_dir"]
    config = (args.config or paths["config"]).expanduser().absolute()
    log_dir = (args.log_dir or paths["log_dir"]).expanduser().absolute()
    exe = Path(sys.argv[0]).absolute() if Path(sys.argv[0]).name == "usv-guidance" else (
        Path(sys.executable).with_name("usv-guidance"))
    text = unit_text(executable=exe, connect=args.connect, config=config, log_dir=log_dir,
                     keep_days=args.keep_days, user=args.user,
                     extra=["--assist"] if args.assist else [])
    try:
        unit_dir.mkdir(parents=True, exist_ok=True)
        target = unit_dir / UNIT_NAME
        target.write_text(text)
    except OSError as exc:
        raise ConfigError("<cli>", "--unit-dir", f"{unit_dir}: {exc.strerror} (run as root, "
                          "use --user, or give --unit-dir)") from None
    ctl = "systemctl --user" if args.user else "sudo systemctl"
    print(f"usv-guidance: wrote {target}")
    if not config.exists():
        print(f"usv-guidance: no config at {config} yet: copy configs/default.yaml there "
              "and edit it (every key optional)")
    print(f"enable it with: {ctl} daemon-reload && {ctl} enable --now {UNIT_NAME}")
    print(f"follow it with: journalctl {'--user ' if args.user else ''}-fu {UNIT_NAME}")
    return 0
