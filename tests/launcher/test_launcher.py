"""The launcher (./warpweft) as a user meets it on the host: paths, mounts, signals, kill -9,
locks and the environment.  Standard library only; run by tests/launcher/run.py.

Two kinds of test:
- with a fake container engine on PATH (a script that records its arguments): what the
  launcher asks of the engine, and what it concludes from the engine's answer; fast;
- with the real engine (podman or docker): whole runs of small cases, skipped where the
  launcher runs the program directly (DOLFINx on the host).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAUNCHER = str(ROOT / "warpweft")
SMALL = ("--nx", "4", "--ny", "2", "--quiet")
SLOW = ("--theta", "30", "--nx", "136", "--ny", "76", "--quiet")  # a run of tens of seconds


def _direct() -> bool:
    """True where the launcher runs the program on the host (DOLFINx imports here)."""
    probe = [sys.executable, "-P", "-c", "import dolfinx"]
    return subprocess.run(probe, capture_output=True).returncode == 0


DIRECT = _direct()
needs_container = unittest.skipIf(DIRECT, "DOLFINx imports on this host: no container is used")
CACHE = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "warpweft"


def launch(*args: str, cwd: str | Path | None = None, env: dict | None = None, timeout=900):
    return subprocess.run(
        [LAUNCHER, *args],
        cwd=cwd or tempfile.gettempdir(),
        env={**os.environ, **(env or {})},
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def _default_signals() -> None:
    """A user's launcher gets Ctrl-C: undo a SIGINT ignored by whatever started the tests (a
    job started with & in a script ignores it, and so would every launcher it starts)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(*args: str, cwd: str | Path | None = None) -> subprocess.Popen:
    return subprocess.Popen(
        [LAUNCHER, *args],
        cwd=cwd or tempfile.gettempdir(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
        preexec_fn=_default_signals,
    )


def engine() -> list[str]:
    if shutil.which("podman"):
        conf = CACHE / "containers.conf"
        return ["env", f"CONTAINERS_CONF={conf}", "podman"]
    return ["docker"]


def containers_of(pid: int) -> list[str]:
    """The running containers that the launcher with this pid started."""
    out = subprocess.run(
        [*engine(), "ps", "-q", "--filter", f"name=warpweft-{pid}-"],
        capture_output=True,
        text=True,
    )
    return out.stdout.split()


def wait_for(predicate, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def one_error_line(test: unittest.TestCase, proc: subprocess.CompletedProcess, code: int) -> str:
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    test.assertEqual(proc.returncode, code, proc.stderr)
    test.assertEqual(len(lines), 1, proc.stderr)
    test.assertTrue(lines[0].startswith("warpweft: error: "), lines[0])
    test.assertNotIn("Traceback", proc.stderr)
    return lines[0]


class Folder(unittest.TestCase):
    """Each test gets a fresh folder outside the checkout."""

    def setUp(self) -> None:
        self.tmp = Path(tempfile.mkdtemp(prefix="warpweft-launcher-"))
        self.addCleanup(shutil.rmtree, self.tmp, True)


# --- a fake engine: what the launcher asks and concludes ------------------------------------


FAKE = r"""#!/bin/sh
# A stand-in for a container engine: records each call, answers as $FAKE_MODE says.
printf '%s\n' "$*" >>"$FAKE_LOG"
for a in "$@"; do printf '%s\0' "$a"; done >>"$FAKE_LOG.args"
printf '\036' >>"$FAKE_LOG.args"
case "$1" in
  --runtime) shift 2 ;;
esac
case "$1" in
  info) exit 0 ;;
  image)
    case "$2:$3" in *:*warpweft-env*) [ "$2" = exists ] && exit "${FAKE_EXISTS:-0}"
      [ "${FAKE_IMAGE:-0}" = 1 ] && echo "Error: No such image: $3" >&2
      exit "${FAKE_IMAGE:-0}" ;; esac
    exit 0 ;;
  build) exit 0 ;;
  run) exit "${FAKE_RUN:-0}" ;;
  *) exit 0 ;;
esac
"""


class FakeEngine(Folder):
    def setUp(self) -> None:
        super().setUp()
        if not shutil.which("python3"):
            self.skipTest("no python3 on the host")
        self.bin = self.tmp / "bin"
        self.bin.mkdir()
        self.log = self.tmp / "engine.log"

    def fake(self, name: str, **env: str) -> dict:
        script = self.bin / name
        script.write_text(FAKE)
        script.chmod(0o755)
        path = f"{self.bin}:{os.environ['PATH']}"
        return {"PATH": path, "FAKE_LOG": str(self.log), "WARPWEFT_FORCE_CONTAINER": "1", **env}

    def run_calls(self) -> list[list[str]]:
        calls = []
        records = (self.log.parent / f"{self.log.name}.args").read_text().split("\036")
        for record in records:
            args = record.split("\0")[:-1]
            while args and args[0] == "--runtime":
                args = args[2:]
            if args and args[0] == "run":
                calls.append(args)
        return calls

    def test_success_without_summary_is_an_error(self) -> None:
        """The engine says 0 but no summary.json arrived: the launcher says so, exit 1."""
        env = self.fake("podman")
        out = self.tmp / "res"
        proc = launch("run", "paper", *SMALL, "--out", str(out), env=env)
        self.assertEqual(proc.returncode, 1, proc.stderr)
        self.assertIn(f"{out}/summary.json did not reach the host", proc.stderr)
        self.assertFalse(out.exists(), "the folder the launcher made is removed again")

    def test_failure_without_record_is_an_error(self) -> None:
        env = self.fake("podman", FAKE_RUN="3")
        proc = launch("run", "paper", *SMALL, "--out", str(self.tmp / "res"), env=env)
        self.assertEqual(proc.returncode, 3)
        self.assertIn("summary.FAILED.json did not reach the host", proc.stderr)

    def test_mounts_only_what_the_run_needs(self) -> None:
        """From /, with a TOML and a mesh elsewhere: the checkout, the output folder, the
        inputs read-only; never / or the working folder; no capabilities, read-only root."""
        out = self.tmp / "out:with colon"
        env = self.fake("podman", PETSC_OPTIONS="-ksp_type cg -snes_monitor")
        case = self.tmp / "in" / "my case.toml"
        case.parent.mkdir()
        case.write_text((ROOT / "solver" / "cases" / "paper.toml").read_text())
        mesh = self.tmp / "in" / "plate.msh"
        mesh.write_text("not read by the fake\n")
        proc = launch("run", str(case), "--mesh", str(mesh), "--out", str(out), cwd="/", env=env)
        self.assertEqual(proc.returncode, 1, proc.stderr)  # the fake writes no summary
        (call,) = self.run_calls()
        mounts = [call[i + 1] for i, a in enumerate(call) if a == "--mount"]
        # the checkout read-only, its JIT cache writable, the launcher's own state (its lease)
        self.assertIn(f"type=bind,src={ROOT},dst={ROOT},ro", mounts)
        self.assertIn(f"type=bind,src={ROOT}/.cache,dst={ROOT}/.cache", mounts)
        self.assertIn(f"type=bind,src={out},dst={out}", mounts)
        self.assertIn(f"type=bind,src={case},dst={case},ro", mounts)
        self.assertIn(f"type=bind,src={mesh},dst={mesh},ro", mounts)
        (state,) = [m for m in mounts if "/launch." in m]
        self.assertTrue(state.startswith(f"type=bind,src={CACHE}/launch."), state)
        self.assertEqual(len(mounts), 6, mounts)
        self.assertNotIn("-v", call)
        self.assertIn("--read-only", call)
        self.assertEqual(call[call.index("--network") + 1], "none")
        self.assertEqual(call[call.index("--cap-drop") + 1], "all")
        self.assertEqual(call[call.index("-w") + 1], "/")  # the container's own /, not the host's
        self.assertIn("PETSC_OPTIONS=-ksp_type cg -snes_monitor", call)
        script = call[call.index("-c") + 1]  # sh -c SCRIPT: seeds the JIT cache, then the solver
        self.assertIn('exec python3 -P -m solver "$@"', script)
        self.assertEqual(call[call.index("-c") + 2 :][1:3], ["run", str(case)])

    def test_docker_builds_on_the_host_network(self) -> None:
        """docker's default bridge is often missing in sandboxes and CI: build with --network
        host, as podman does."""
        env = self.fake("docker", FAKE_IMAGE="1", WARPWEFT_ENGINE="docker")
        env["CONTAINERS_CONF"] = ""
        launch("run", "paper", *SMALL, "--out", str(self.tmp / "res"), env=env)
        builds = [line for line in self.log.read_text().splitlines() if line.startswith("build")]
        self.assertEqual(len(builds), 1, self.log.read_text())
        self.assertIn("--network host", builds[0])

    def test_the_engine_is_chosen_explicitly(self) -> None:
        """WARPWEFT_ENGINE picks the engine; a bad value, or an engine that is not there, is
        one line; a docker daemon that answers does not take over from the recorded podman."""
        env = self.fake("docker", WARPWEFT_ENGINE="lxc")
        line = one_error_line(self, launch("run", "paper", *SMALL, env=env, cwd=self.tmp), 2)
        self.assertIn("WARPWEFT_ENGINE must be podman or docker", line)
        if shutil.which("podman") and (CACHE / "engine").read_text().strip() == "podman":
            env = self.fake("docker")  # answers `docker info`, and would hold no image
            launch("run", "paper", *SMALL, "--out", str(self.tmp / "r"), env=env)
            self.assertFalse(self.log.exists(), "the recorded podman is kept; docker untouched")

    def test_an_engine_error_is_not_a_missing_image(self) -> None:
        """`podman image exists` failing (125) is reported, never taken as 'build it'."""
        env = self.fake("podman", FAKE_EXISTS="125", WARPWEFT_ENGINE="podman")
        proc = launch("run", "paper", *SMALL, "--out", str(self.tmp / "r"), env=env)
        line = one_error_line(self, proc, 1)
        self.assertIn("the container engine podman failed", line)
        calls = self.log.read_text().splitlines()
        self.assertFalse([c for c in calls if c.startswith(("build", "pull", "import"))], calls)


# --- bad paths: one line, exit 2, nothing written, before any container ----------------------


class BadPaths(Folder):
    def test_out_is_a_file(self) -> None:
        f = self.tmp / "file"
        f.write_text("mine\n")
        line = one_error_line(self, launch("run", "paper", *SMALL, "--out", str(f)), 2)
        self.assertIn("is a file, not a folder", line)
        self.assertEqual(f.read_text(), "mine\n")

    def test_out_below_a_file(self) -> None:
        f = self.tmp / "file"
        f.write_text("mine\n")
        line = one_error_line(self, launch("run", "paper", *SMALL, "--out", f"{f}/sub"), 2)
        self.assertIn("cannot be created", line)

    def test_empty_out(self) -> None:
        line = one_error_line(self, launch("run", "paper", *SMALL, "--out", "", cwd=self.tmp), 2)
        self.assertIn("empty", line)
        self.assertEqual(os.listdir(self.tmp), [])  # not the default folder results/paper

    def test_mesh_is_a_folder(self) -> None:
        folder = self.tmp / "meshes"
        folder.mkdir()
        line = one_error_line(self, launch("run", "paper", "--mesh", str(folder)), 2)
        self.assertIn("is a folder, not a .msh file", line)
        self.assertEqual(os.listdir(folder), [])

    def test_restart_from_tmp_itself(self) -> None:
        line = one_error_line(self, launch("run", "paper", "--restart", "/tmp"), 2)
        self.assertIn("below it", line)

    def test_comma_is_refused(self) -> None:
        line = one_error_line(self, launch("run", "paper", "--out", str(self.tmp / "a,b")), 2)
        self.assertIn("comma", line)
        self.assertEqual(os.listdir(self.tmp), [])

    def test_system_folder_is_refused(self) -> None:
        line = one_error_line(self, launch("run", "paper", "--out", "/usr/warpweft-test"), 2)
        self.assertIn("system folder", line)
        self.assertFalse(Path("/usr/warpweft-test").exists())

    def test_misspelt_flag_gets_the_nearest(self) -> None:
        line = one_error_line(self, launch("run", "paper", "--thetta", "30"), 2)
        self.assertIn("did you mean --theta?", line)

    def test_help_shows_defaults_and_examples(self) -> None:
        proc = launch("run", "--help")
        self.assertEqual(proc.returncode, 0, proc.stderr)
        self.assertIn("(default: 1)", proc.stdout)  # --np
        self.assertIn("examples:", proc.stdout)


# --- whole runs through the real engine -------------------------------------------------------


@needs_container
class Runs(Folder):
    def summary(self, folder: Path, name: str = "summary.json") -> dict:
        return json.loads((folder / name).read_text())

    def test_odd_characters_work(self) -> None:
        out = self.tmp / "réﬁne d:ir" / "x y"
        proc = launch("run", "paper", *SMALL, "--out", str(out))
        self.assertEqual(proc.returncode, 0, proc.stderr)
        self.assertTrue(self.summary(out)["converged"])

    def test_from_root_and_relative_out(self) -> None:
        """From /, nothing of / is mounted; a relative --out means what it means on the host."""
        proc = launch("run", "paper", *SMALL, "--out", os.path.relpath(self.tmp / "r", "/"),
                      cwd="/")  # fmt: skip
        self.assertEqual(proc.returncode, 0, proc.stderr)
        self.assertTrue(self.summary(self.tmp / "r")["converged"])

    def test_bad_input_leaves_no_folder(self) -> None:
        out = self.tmp / "new" / "deeper"
        line = one_error_line(self, launch("run", "paper", *SMALL, "--eta", "-1", "--out",
                                           str(out)), 2)  # fmt: skip
        self.assertIn("contact.eta", line)
        self.assertEqual(os.listdir(self.tmp), [])

    def test_failed_run_keeps_the_good_one(self) -> None:
        out = self.tmp / "d"
        self.assertEqual(launch("run", "paper", *SMALL, "--out", str(out)).returncode, 0)
        good = (out / "summary.json").read_bytes()
        fields = (out / "fields.h5").read_bytes()
        proc = launch("run", "paper-slip", "--quiet", "-snes_max_it", "1", "--out", str(out))
        self.assertEqual(proc.returncode, 3, proc.stderr)
        self.assertEqual((out / "summary.json").read_bytes(), good)
        self.assertEqual((out / "fields.h5").read_bytes(), fields)
        failed = self.summary(out, "summary.FAILED.json")
        self.assertFalse(failed["converged"])
        self.assertIn("summary.FAILED.json", proc.stderr)
        # a later converged run removes the stale failure record
        self.assertEqual(launch("run", "paper", *SMALL, "--out", str(out)).returncode, 0)
        self.assertFalse((out / "summary.FAILED.json").exists())

    def test_two_runs_into_one_folder(self) -> None:
        out = self.tmp / "d"
        first = start("run", "paper-slip", *SLOW, "--out", str(out))
        self.addCleanup(first.kill)
        wait_for(lambda: (out / ".lock").exists(), 120, "the first run's lock")
        second = launch("run", "paper", *SMALL, "--out", str(out))
        line = one_error_line(self, second, 2)
        self.assertIn("in use by another run", line)
        first.send_signal(signal.SIGTERM)
        self.assertEqual(first.wait(120), 143)
        self.assertFalse((out / "summary.json").exists())

    def test_sigterm_and_sigint_end_the_container(self) -> None:
        # SIGTERM in the solve; SIGINT as soon as the container exists, before python runs
        # (a shell or python as the container's PID 1 would drop it: the container has --init)
        for sig, code, delay in ((signal.SIGTERM, 143, 2.0), (signal.SIGINT, 130, 0.0)):
            out = self.tmp / sig.name
            proc = start("run", "paper-slip", *SLOW, "--out", str(out))
            self.addCleanup(proc.kill)
            pid = proc.pid
            wait_for(lambda pid=pid: bool(containers_of(pid)), 120, "the container")
            time.sleep(delay)
            proc.send_signal(sig)
            self.assertEqual(proc.wait(120), code, proc.stderr.read())
            self.assertEqual(containers_of(proc.pid), [])
            self.assertFalse(out.exists(), "the folder the launcher made is removed again")

    def test_a_signal_before_the_container_starts_ends_the_launcher(self) -> None:
        out = self.tmp / "early"
        proc = start("run", "paper-slip", *SLOW, "--out", str(out))
        self.addCleanup(proc.kill)
        time.sleep(0.3)  # the launcher is still planning: no container yet
        proc.send_signal(signal.SIGINT)
        self.assertEqual(proc.wait(120), 130)
        time.sleep(1)
        self.assertEqual(containers_of(proc.pid), [])
        self.assertFalse(out.exists(), "nothing is written")

    def test_kill_9_ends_the_container(self) -> None:
        out = self.tmp / "d"
        proc = start("run", "paper-slip", *SLOW, "--out", str(out))
        wait_for(lambda: bool(containers_of(proc.pid)), 120, "the container")
        proc.kill()
        proc.wait()
        wait_for(lambda: not containers_of(proc.pid), 30, "the container to end")
        time.sleep(3)
        self.assertFalse((out / "summary.json").exists())

    def test_petsc_options_reach_the_run(self) -> None:
        log = self.tmp / "r" / "log.txt"  # a viewer writes into the output folder only
        proc = launch("run", "paper", *SMALL, "--out", str(self.tmp / "r"),
                      env={"PETSC_OPTIONS": f"-log_view :{log}"})  # fmt: skip
        self.assertEqual(proc.returncode, 0, proc.stderr)
        self.assertIn("PETSc Performance Summary", log.read_text())

    def test_more_ranks_than_cores(self) -> None:
        n = (os.cpu_count() or 1) + 1
        proc = launch("run", "paper", *SMALL, "--np", str(n), "--out", str(self.tmp / "r"))
        self.assertEqual(proc.returncode, 0, proc.stderr)
        warnings = [line for line in proc.stderr.splitlines() if line.strip()]
        self.assertEqual(len(warnings), 1, proc.stderr)
        self.assertIn("oversubscribed", warnings[0])
        self.assertEqual(self.summary(self.tmp / "r")["ranks"], n)

    def test_a_folder_named_solver_does_not_hijack(self) -> None:
        decoy = self.tmp / "work"
        (decoy / "solver").mkdir(parents=True)
        hijack = "import sys; print('HIJACKED'); sys.exit(7)\n"
        for name in ("solver.py", "solver/__init__.py", "solver/__main__.py", "dolfinx.py"):
            (decoy / name).write_text(hijack)
        version = launch("--version", cwd=decoy)
        self.assertEqual(version.returncode, 0, version.stdout + version.stderr)
        self.assertNotIn("HIJACKED", version.stdout)
        self.assertIn("dolfinx 0.9", version.stdout)
        run = launch("run", "paper", *SMALL, "--np", "2", "--out", "res", cwd=decoy)
        self.assertEqual(run.returncode, 0, run.stdout + run.stderr)
        self.assertNotIn("HIJACKED", run.stdout)
        self.assertEqual(self.summary(decoy / "res")["ranks"], 2)


if __name__ == "__main__":
    unittest.main()


# --- trust: the user's files, the checkout, the edges ----------------------------------------


class Trust(Folder):
    def test_a_folder_of_the_users_is_refused_and_kept(self) -> None:
        """A non-empty folder that holds no warpweft result: one line naming what is in it,
        before any container; restart/notes.txt, adapted_mesh.png and mydata.csv all stay."""
        out = self.tmp / "userproj"
        (out / "restart").mkdir(parents=True)
        for name in ("restart/notes.txt", "adapted_mesh.png", "mydata.csv"):
            (out / name).write_text("the user's\n")
        line = one_error_line(self, launch("run", "paper", *SMALL, "--out", str(out)), 2)
        self.assertIn("holds no warpweft result (adapted_mesh.png, mydata.csv, restart)", line)
        for name in ("restart/notes.txt", "adapted_mesh.png", "mydata.csv"):
            self.assertEqual((out / name).read_text(), "the user's\n")

    def test_a_case_file_cannot_rewrite_the_checkout(self) -> None:
        """[solver.petsc] ksp_view = "ascii:<checkout>/README.md" is refused in one line."""
        readme = (ROOT / "README.md").read_bytes()
        for target in ("README.md", "solver/__init__.py"):
            case = self.tmp / "hostile.toml"
            text = (ROOT / "solver" / "cases" / "paper.toml").read_text()
            case.write_text(f'{text}\n[solver.petsc]\nksp_view = "ascii:{ROOT / target}"\n')
            proc = launch("run", str(case), *SMALL, "--out", str(self.tmp / "r"))
            self.assertIn("outside the output folder", one_error_line(self, proc, 2))
            proc = launch("run", "paper", *SMALL, "--out", str(self.tmp / "r"),
                          env={"PETSC_OPTIONS": f"-log_view :{ROOT / target}"})  # fmt: skip
            self.assertIn("outside the output folder", one_error_line(self, proc, 2))
        self.assertEqual((ROOT / "README.md").read_bytes(), readme)
        self.assertFalse((self.tmp / "r").exists())

    def test_shell_and_help_run_nothing_they_should_not(self) -> None:
        proc = launch("shell", "--help")
        self.assertEqual(proc.returncode, 0, proc.stderr)
        self.assertIn("usage: warpweft shell", proc.stdout)
        proc = launch("test", "--help")
        self.assertNotIn("launcher tests", proc.stderr)

    def test_stale_launcher_files_are_cleaned(self) -> None:
        """A launcher killed with -9 leaves its folder in the cache; the next start removes
        it (its lease is free), and never a live launcher's."""
        stale = CACHE / "launch.deadbeef"
        stale.mkdir(parents=True, exist_ok=True)
        (stale / "lease").write_text("")
        (stale / "plan").write_text("rw\t/x\n")
        launch("run", "paper", "--out", "", cwd=self.tmp)  # any start; refused at once
        self.assertFalse(stale.exists())

    def test_the_launcher_through_a_symlink(self) -> None:
        link = self.tmp / "bin" / "ww"
        link.parent.mkdir()
        link.symlink_to(LAUNCHER)
        proc = subprocess.run([str(link), "run", "paper", "--out", ""], cwd=self.tmp,
                              capture_output=True, text=True, stdin=subprocess.DEVNULL)  # fmt: skip
        self.assertIn("empty", one_error_line(self, proc, 2))
        self.assertNotIn("ModuleNotFoundError", proc.stderr)

    @needs_container
    def test_results_through_symlinks_tilde_and_dotdot(self) -> None:
        """--out through a symlink, --out=~/res (no shell expansion after =), and a path with
        .. in it: the results reach the host, at the path resolved once there."""
        real = self.tmp / "real"
        real.mkdir()
        (self.tmp / "link").symlink_to(real)
        home = self.tmp / "home"
        home.mkdir()
        for out, where in (("link", real), ("--out=~/res", home / "res"),
                           ("nonexist/../dd", self.tmp / "dd")):  # fmt: skip
            args = [out] if out.startswith("--") else ["--out", out]
            proc = launch("run", "paper", *SMALL, *args, cwd=self.tmp, env={"HOME": str(home)})
            self.assertEqual(proc.returncode, 0, proc.stderr)
            self.assertTrue((where / "summary.json").is_file(), where)
        self.assertEqual(list(home.glob(".partial-*")), [])

    @needs_container
    def test_a_local_file_named_like_a_case(self) -> None:
        (self.tmp / "paper").write_text("not a case\n")
        proc = launch("run", "paper", *SMALL, "--out", str(self.tmp / "r"), cwd=self.tmp)
        self.assertEqual(proc.returncode, 0, proc.stderr)
        self.assertIn("is the shipped case; the local file of that name is not read", proc.stderr)

    @needs_container
    def test_shell_command_not_found(self) -> None:
        for name in ("no-such-command", ""):
            proc = launch("shell", name)
            self.assertEqual(proc.returncode, 127, proc.stderr)
            self.assertEqual(proc.stderr.strip(), f"warpweft: command not found: {name}".strip())

    @needs_container
    def test_sighup_ends_the_run_in_one_line(self) -> None:
        out = self.tmp / "hup"
        proc = start("run", "paper-slip", *SLOW, "--out", str(out))
        self.addCleanup(proc.kill)
        wait_for(lambda: bool(containers_of(proc.pid)), 120, "the container")
        time.sleep(3)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGHUP)
        code = proc.wait(60)
        elapsed = time.monotonic() - t0
        err = proc.stderr.read()
        self.assertEqual(code, 129, err)
        self.assertLess(elapsed, 5.0)
        self.assertEqual(
            err.strip(), "warpweft: error: interrupted by SIGHUP; no partial results written"
        )
        self.assertFalse(out.exists(), "no .partial-*, no .lock: the folder it made is gone")

    @needs_container
    def test_no_result_lands_after_the_launcher_died(self) -> None:
        """kill -9 of the launcher and of its watchdog, so that the container lives on: the run
        finds the launcher's lease free at its commit, and commits nothing."""
        out = self.tmp / "orphan"
        proc = start("run", "paper-slip", "--theta", "30", "--nx", "68", "--ny", "38",
                     "--quiet", "--out", str(out))  # fmt: skip
        self.addCleanup(proc.kill)
        wait_for(lambda: bool(containers_of(proc.pid)), 120, "the container")
        # the watchdog alone (the engine's client and its monitor must live on)
        pattern = f"^bash -c while kill -0 .* warpweft-{proc.pid}-"
        watchdogs = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True)
        watchdogs = watchdogs.stdout.split()
        self.assertEqual(len(watchdogs), 1, watchdogs)
        os.kill(int(watchdogs[0]), signal.SIGKILL)
        proc.kill()
        proc.wait()
        wait_for(lambda: not containers_of(proc.pid), 300, "the orphaned run to end")
        self.assertFalse((out / "summary.json").exists(), "nothing committed after the launcher")
        self.assertEqual([p.name for p in out.glob(".partial-*")], [])
