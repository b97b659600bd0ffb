"""Every code block of README.md and docs/client.md is run here, or named with the reason it cannot be.

Python blocks run as scripts against one ndod on the embedded simulated arm, started as the README
starts it (``.venv/bin/ndod --config sim &``, ``.venv/bin/`` being this interpreter's bin) with
``RUNTIME_DIRECTORY`` set, so that the blocks find its socket from the config exactly as written
(``Arm(config="sim")``, ``ndoctl`` without --socket). Shell blocks run one command a line: a line of
ndoctl verbs in the foreground (``a && b`` too) runs as is, ndoctl in this process (its start-up, paid
~20 times, would be most of the run time; the entry point is the same ``ndoarm.cli.main``), in the
same environment and working directory, and a ``-> STATE`` in its comment is waited for; unless the
tables below say otherwise (not runnable here, checked by ndoctl's parser only, or amended) and why.
YAML blocks are config fragments: ``ndoctl config check``. A block in any other language, a shell
line in no table that is not such an ndoctl line, or a table entry no doc has any more fails the
test. Before each block the daemon is brought back to IDLE, the state the docs' sessions start from.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from ndoarm.cli import build_parser
from ndoarm.cli import main as ndoctl
from ndoarm.ipc import Client, IpcError

from .conftest import ROOT
from .support import until, wait_until

BIN = Path(sys.executable).parent
DOCS = ("README.md", "docs/client.md")
COMMENT = re.compile(r"(?:^|\s)#(.*)$")
STATES = ("IDLE", "HOLD", "RUNNING", "STOPPING", "FAULT", "HOMING", "STREAMING")

# the daemon the README's session starts: the fixture runs this line (in the background), once
DAEMON = ("Operating ndod", ".venv/bin/ndod --config sim &")

# (section, command): why it is not run here (reviewed; each names what covers it instead, if anything)
NOT_RUNNABLE: dict[tuple[str, str], str] = {
    ("ndoarm", "make demo"): "the venv set-up around tests/test_demo.py, which runs the demo's job",
    ("ndoarm", "make unit"): "the test suite that runs this test",
    ("ndoarm", "make test"): "the test suite that runs this test, then the HIL suite (vcan0 or root)",
    **{
        ("Running as a service", c): "root and systemd: installs to /etc and /usr/local, starts a unit "
        "(tests/test_ipc.py checks the unit with systemd-analyze verify)"
        for c in (
            "sudo useradd --system --user-group ndoarm",
            "sudo python3 -m pip install .",
            "sudo install -D -m 0644 configs/can0.yaml /etc/ndoarm/can0.yaml",
            "sudo install -m 0644 systemd/80-can0.network /etc/systemd/network/"
            " && sudo systemctl restart systemd-networkd",
            "sudo install -m 0644 systemd/ndod@.service /etc/systemd/system/ && sudo systemctl daemon-reload",
            "sudo systemctl enable --now ndod@can0",
            "journalctl -u ndod@can0 -f",
        )
    },
    ("Hardware in the loop", "make hil"): "vcan0, or root for the qemu guest: the HIL gate itself",
    ("Hardware in the loop", "make hil-full"): "vcan0, or root for the qemu guest: the HIL experiments",
    **{
        ("Hardware in the loop", c): "vcan0 (ndo-simarm and ndod on a SocketCAN bus): tests/hil does this"
        for c in (
            ".venv/bin/ndo-simarm --config configs/vcan.yaml --pace lockstep --ground-truth /tmp/truth.csv &",
            ".venv/bin/ndod --config configs/vcan.yaml &",
            ".venv/bin/ndoctl enable && .venv/bin/ndoctl start paper",
        )
    },
    (
        "Motor protocol and bus captures",
        ".venv/bin/python -m can.logger -i socketcan -c can0 -f capture.log",
    ): ("can0 (a real bus); tests/test_protocol.py decodes the codec's frames with the same DBC"),
    ("Motor protocol and bus captures", ".venv/bin/cantools decode dbc/platform.dbc < capture.log"): (
        "a capture from can0 (the line above)"
    ),
    (
        "Motor protocol and bus captures",
        ".venv/bin/cantools plot dbc/platform.dbc '*t_ff' 'ELBOW_REPLY.position' < capture.log",
    ): "a capture from can0, and a display",
    ("Layout and benchmarks", "make bench"): "figures, not pass/fail: minutes of CPU on a shared machine",
}

# (section, command): checked by ndoctl's own parser (a renamed verb or option fails), not run, because
_SIMULATE = "minutes of CPU (6 controllers, RK4 at 1e-4 s); tests/test_offline.py runs the same paths short"
PARSE_ONLY: dict[tuple[str, str], str] = {
    ("The offline simulator", f".venv/bin/ndoctl simulate {a}"): _SIMULATE
    for a in (
        "--scenario paper-sim --controller all --mode continuous --out out/paper-cont",
        "--scenario platform --controller ndo-bgftsmc,bgftsmc --mode sampled --out out/pl",
        "--scenario paper-sim --mode both --disturbance-step --out out/step",
        "--sweep --scenario both --controller paper --out out/sweep",
    )
}

# (section, command): run with these arguments appended, because
AMENDED: dict[tuple[str, str], tuple[str, str]] = {
    ("Operating ndod", ".venv/bin/ndoctl watch"): ("--duration 1", "it runs until Ctrl-C"),
}

# what the README's session assumes the operator has at hand, in the working directory
FILES = {"my-path.csv": "t,q1,q2,q3\n0,0,-1.5,0\n1,0.3,-1.4,0.2\n2,0.1,-1.3,0.1\n"}
COPIED = ("dbc",)  # the repository's paths the runnable lines read (`ndoctl dbc check`: ./dbc)
# every path under /tmp/ in a runnable line is moved to the test's own directory (a shared machine)


@dataclass(frozen=True)
class Block:
    doc: str
    line: int
    lang: str
    section: str
    text: str

    @property
    def id(self) -> str:
        return f"{self.doc}:{self.line}:{self.lang}"


def blocks() -> list[Block]:
    """The fenced blocks of DOCS, each with the heading (# or ##) it stands under."""
    out = []
    for doc in DOCS:
        section, fence, body = "", None, []
        for i, line in enumerate((ROOT / doc).read_text().splitlines(), 1):
            if fence is None and (m := re.fullmatch(r"```(\w*)\s*", line)):
                fence, start, body = m.group(1), i, []
            elif fence is not None and line.strip() == "```":
                out.append(Block(doc, start, fence, section, "\n".join(body) + "\n"))
                fence = None
            elif fence is not None:
                body.append(line)
            elif m := re.fullmatch(r"#{1,2} (.+)", line):
                section = m.group(1).strip()
        assert fence is None, f"{doc}: a block opened at line {start} is never closed"
    return out


def commands(b: Block) -> list[tuple[str, str]]:
    """(command, its comment) per line of a shell block; comment-only lines dropped."""
    out = []
    for raw in b.text.splitlines():
        m = COMMENT.search(raw)
        cmd = (raw[: m.start()] if m else raw).strip()
        if cmd:
            out.append((cmd, m.group(1) if m else ""))
    return out


def _is_verb(cmd: str) -> bool:
    """ndoctl alone, in the foreground (an ndod line is the DAEMON's, or in a table)."""
    return all(re.fullmatch(r"\.venv/bin/ndoctl( [^&]*)?", part.strip()) for part in cmd.split("&&"))


def classify(b: Block, cmd: str) -> str | None:
    key = (b.section, cmd)
    if key == DAEMON:
        return "daemon"
    if key in NOT_RUNNABLE:
        return "skip"
    if key in PARSE_ONLY:
        return "parse"
    if key in AMENDED or _is_verb(cmd):
        return "run"
    return None


def test_every_block_is_run_or_has_a_reason():
    seen = set()
    unknown = []
    for b in blocks():
        if b.lang not in ("sh", "python", "yaml"):
            unknown.append(f"{b.id}: a {b.lang or 'plain'} block (fence it sh, python or yaml)")
        for cmd, _ in commands(b) if b.lang == "sh" else []:
            seen.add((b.section, cmd))
            if classify(b, cmd) is None:
                unknown.append(f"{b.id} [{b.section}]: {cmd!r}: in no table, and not an ndoctl verb")
    assert not unknown, "\n".join(unknown)
    stale = [k for k in (DAEMON, *NOT_RUNNABLE, *PARSE_ONLY, *AMENDED) if k not in seen]
    assert not stale, f"table entries no doc has: {stale}"
    assert all(reason.strip() for reason in [*NOT_RUNNABLE.values(), *PARSE_ONLY.values()])


def test_a_line_in_no_table_is_not_run():
    b = Block("README.md", 1, "sh", "Operating ndod", "")
    assert classify(b, ".venv/bin/ndoctl status") == "run"
    assert classify(b, ".venv/bin/ndoctl record stop && .venv/bin/ndoctl plot x.csv") == "run"
    assert classify(b, ".venv/bin/ndod --config sim &") == "daemon"
    for cmd in ("rm -rf out", ".venv/bin/ndod --config vcan", ".venv/bin/ndoctl watch &", "make demo"):
        assert classify(b, cmd) is None, cmd
    assert classify(Block("README.md", 1, "sh", "Elsewhere", ""), ".venv/bin/ndod --config sim &") is None


class Session:
    """The README's daemon and the operator's environment: a working directory, the venv's bin on PATH,
    RUNTIME_DIRECTORY where ndod puts its socket and ndoctl / Arm look for it."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.work = tmp / "work"
        self.work.mkdir()
        for name in COPIED:
            shutil.copytree(ROOT / name, self.work / name)
        for name, content in FILES.items():
            (self.work / name).write_text(content)
        rt = tmp / "run"
        rt.mkdir(mode=0o700)
        env = {k: v for k, v in os.environ.items() if k not in ("NDOD_SOCKET", "STATE_DIRECTORY")}
        (tmp / "xdg").mkdir(mode=0o700)  # ndoctl record's state file goes there, not to /tmp
        env.update(RUNTIME_DIRECTORY=str(rt), XDG_RUNTIME_DIR=str(tmp / "xdg"))
        env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), *filter(None, [env.get("PYTHONPATH")])])
        self.env = env
        self.log = (tmp / "ndod.log").open("w")
        argv = shlex.split(DAEMON[1].removesuffix("&").replace(".venv/bin/", f"{BIN}/"))
        self.proc = subprocess.Popen(argv, cwd=self.work, env=env, stdout=self.log, stderr=subprocess.STDOUT)
        self.sock = self._socket()
        self._wait_ready()

    def local(self, cmd: str) -> str:
        return cmd.replace("/tmp/", f"{self.tmp}/")

    def _socket(self) -> Path:
        """Where ndoctl looks from `--config sim` in this environment (ndoctl's own answer)."""
        code = "from ndoarm.ipc.settings import config_socket; print(config_socket('sim', None))"
        out = subprocess.run([sys.executable, "-c", code], env=self.env, capture_output=True, text=True)
        return Path(out.stdout.strip())

    def status(self) -> dict:
        with Client(self.sock) as c:
            return c.call("status")

    def _wait_ready(self) -> None:
        def up() -> bool:
            if self.proc.poll() is not None:
                return True  # it exited: said below
            try:
                return all(j["reply_age_cycles"] is not None for j in self.status()["joints"])
            except IpcError:
                return False

        if not until(up, 60, 0.05) or self.proc.poll() is not None:
            raise RuntimeError(f"ndod did not come up: {(self.tmp / 'ndod.log').read_text()[-2000:]}")

    def wait_state(self, state: str, timeout: float = 60.0) -> None:
        wait_until(lambda: self.status()["state"] == state, f"state {state}", timeout, 0.05)

    def to_idle(self) -> None:
        with Client(self.sock) as c:
            state = c.call("status")["state"]
            if state == "FAULT":
                c.call("reset")
            elif state in ("RUNNING", "STOPPING", "STREAMING", "HOMING"):
                c.call("estop")
                self.wait_state("FAULT")
                c.call("reset")
            elif state == "HOLD":
                c.call("disable")
        self.wait_state("IDLE")

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.log.close()


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    s = Session(tmp_path_factory.mktemp("docs"))
    yield s
    s.stop()


def _run(s: Session, argv: list[str], what: str, timeout: float = 120) -> str:
    p = subprocess.run(argv, cwd=s.work, env=s.env, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"{what}: exit {p.returncode}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p.stdout


def _ndoctl(s: Session, line: str, what: str, mp: pytest.MonkeyPatch, capsys) -> None:
    """A line of ndoctl verbs (``a && b``), in this process, as the shell would run it in s.env."""
    with mp.context() as m:
        m.chdir(s.work)
        for k in set(os.environ) - set(s.env):
            m.delenv(k)
        for k, v in s.env.items():
            m.setenv(k, v)
        for part in line.split("&&"):
            argv = shlex.split(part)
            assert argv[0] == ".venv/bin/ndoctl", what
            try:
                rc = ndoctl(argv[1:])
            except SystemExit as e:  # argparse: a verb or an option the parser does not know
                rc = e.code
            out = capsys.readouterr()
            assert rc == 0, f"{what}: `{part.strip()}` exit {rc}\n{out.out[-3000:]}\n{out.err[-3000:]}"


def _sh(s: Session, b: Block, mp: pytest.MonkeyPatch, capsys) -> None:
    for cmd, comment in commands(b):
        kind = classify(b, cmd)
        assert kind is not None, f"{b.id}: {cmd!r} is in no table"  # test_every_block_... says which
        if kind in ("daemon", "skip"):
            continue
        if kind == "parse":
            argv = shlex.split(cmd)
            assert argv[0] == ".venv/bin/ndoctl", cmd
            try:
                build_parser().parse_args(argv[1:])
            except SystemExit as e:
                pytest.fail(f"{b.id}: ndoctl refuses {cmd!r} (exit {e.code})")
            continue
        amended = f"{cmd} {AMENDED[(b.section, cmd)][0]}" if (b.section, cmd) in AMENDED else cmd
        _ndoctl(s, s.local(amended), f"{b.id}: {cmd}", mp, capsys)
        then = [x for x in re.findall(r"-> ([A-Z]+)", comment) if x in STATES]
        if then:
            s.wait_state(then[-1])


def _python(s: Session, b: Block, mp: pytest.MonkeyPatch, capsys) -> None:
    _run(s, [sys.executable, "-c", b.text], f"{b.id} (python)")


def _yaml(s: Session, b: Block, mp: pytest.MonkeyPatch, capsys) -> None:
    f = s.work / f"block-{Path(b.doc).stem}-{b.line}.yaml"
    f.write_text(b.text)
    _ndoctl(s, f".venv/bin/ndoctl config check {f}", f"{b.id}: ndoctl config check", mp, capsys)


RUN = {"sh": _sh, "python": _python, "yaml": _yaml}


def _runnable(b: Block) -> bool:
    """A block with a line to run here. The others (every line NOT_RUNNABLE or the daemon's own) are not
    made tests at all, so none shows as a skip: test_every_block_is_run_or_has_a_reason keeps them in
    the reviewed table."""
    kinds = {classify(b, c) for c, _ in commands(b)} if b.lang == "sh" else {"run"}
    return not kinds <= {"skip", "daemon"}


@pytest.mark.parametrize("b", [pytest.param(b, id=b.id) for b in blocks() if _runnable(b)])
def test_the_block_runs(session, b, monkeypatch, capsys):
    if b.lang not in RUN:
        pytest.fail(f"{b.id}: a {b.lang or 'plain'} block")
    session.to_idle()
    RUN[b.lang](session, b, monkeypatch, capsys)
