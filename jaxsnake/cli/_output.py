"""Safe output folders, shared by every command that writes files (`simulate`, `thesis`,
`optimize`).

    with OutputDir.open(args, "simulate") as out:    # checks --out before any work
        ...compute...
        write_csv(out / "trajectory.csv", traj)      # written into a staging folder
        out.commit(status="success")                 # moved into place, manifest last

The rules, in the order they apply:

1. **Checked first.** `open` and entering its `with` run before the command computes
   anything. `--out` naming an existing file, or a folder that cannot be created or written
   (e.g. `/proc/x`), is a `UsageError` (exit status 2, one line). The staging folder is
   made on entering the `with`, once SIGINT is handled, so an interrupt never leaves it
   behind.
2. **Nothing of the user's is replaced without `--force`.** A missing or empty folder is
   written. A folder that holds only the outputs of an earlier run of the *same* command
   (its `manifest.json`, and files whose sizes and SHA-256 still match it) is rewritten: a
   rerun replaces its own outputs, and outputs of the earlier run that this run does not
   write are removed, so the folder never mixes two runs. Anything else (a file the
   manifest does not list, a listed file changed since, another command's outputs, no
   manifest) is refused unless `--force` (alias `--overwrite`) is given; with `--force` the
   command's own file names are replaced and every other file is left alone (outputs of an
   earlier run of the same command that are still unchanged are removed as without it).
3. **Staged, then swapped.** Files are written into a staging folder
   `DIR/.jaxsnake-partial-*` and only moved into place (`os.replace`, atomic per file) by
   `commit`, with SIGINT held back until the swap is done. The old `manifest.json` is
   removed first and the new one written last, so a folder without a manifest, or whose
   files differ from it (`check_folder`), is recognisably incomplete.
4. **Interrupted or failed: nothing changes.** An exception or a SIGINT before `commit`
   removes the staging folder (and the output folder if this run created it), leaving the
   previous contents exactly as they were.

`manifest.json` holds `format`, `command`, `argv` (the command line), `version`, `status`
("success" or "stopped_early"), `detail`, `exit_code`, `created` (UTC, ISO 8601) and
`files`: `{name: {"size": bytes, "sha256": hex}}`.
"""

import contextlib
import datetime
import hashlib
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
from pathlib import Path

MANIFEST = "manifest.json"
FORMAT = "jaxsnake-output/1"
STAGING_PREFIX = ".jaxsnake-partial-"


def add_output_arguments(parser, help: str = "output directory", required: bool = True) -> None:
    """`--out DIR` (required unless `required=False`, then default `None`) and
    `--force`/`--overwrite`."""
    parser.add_argument("--out", required=required, default=None, help=help)
    parser.add_argument(
        "--force",
        "--overwrite",
        dest="force",
        action="store_true",
        help="write into a non-empty folder that holds other files (they are kept; files of "
        "the same names are replaced)",
    )


def file_digest(path) -> dict:
    """{"size": bytes, "sha256": hex digest} of a file."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return {"size": size, "sha256": h.hexdigest()}


def read_manifest(folder) -> dict | None:
    """The folder's `manifest.json` if it is one of ours, else None."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != FORMAT or not isinstance(data.get("files"), dict):
        return None
    return data


def check_folder(folder) -> list[str]:
    """What is wrong with an output folder: [] when it holds a manifest and every file the
    manifest lists, with the listed size and SHA-256; otherwise one line per problem."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    if manifest is None:
        return [f"{folder} has no valid {MANIFEST}: the run did not complete"]
    problems = []
    for name, want in manifest["files"].items():
        path = folder / name
        if not path.is_file():
            problems.append(f"{name} is missing")
        elif file_digest(path) != {"size": want.get("size"), "sha256": want.get("sha256")}:
            problems.append(f"{name} differs from {MANIFEST}")
    return problems


def _foreign_entries(folder: Path, command: str) -> tuple[list[str], dict | None]:
    """Entries of `folder` that are not outputs of an earlier, intact run of `command`,
    and that run's manifest (None if there is none of this command)."""
    entries = sorted(e.name for e in folder.iterdir() if not e.name.startswith(STAGING_PREFIX))
    manifest = read_manifest(folder)
    if manifest is None or manifest.get("command") != command:
        return entries, None
    foreign = []
    for name in entries:
        if name == MANIFEST:
            continue
        want = manifest["files"].get(name)
        path = folder / name
        if want is None or not path.is_file() or path.is_symlink():
            foreign.append(name)
        elif file_digest(path) != {"size": want.get("size"), "sha256": want.get("sha256")}:
            foreign.append(name)
    return foreign, manifest


@contextlib.contextmanager
def _sigint_held():
    """Hold SIGINT back for the duration (main thread only); re-raise it afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.default_int_handler)
    if caught:
        raise KeyboardInterrupt


class OutputDir:
    """One command's output folder: check, stage, commit (see the module docstring).

    Use `OutputDir.open(...)` as a context manager; `out / name` is where to write `name`
    (inside the staging folder), `out.dest / name` its final path."""

    def __init__(self, dest: Path, command: str, argv, force: bool):
        self.interrupts: list[int] = []  # SIGINTs seen while open (one may be swallowed)
        self.previous_handler = None
        self.previous_hook = None
        self.dest = dest
        self.command = command
        self.argv = list(argv) if argv is not None else None
        self.force = force
        self.staging: Path | None = None
        self.previous: dict | None = None  # the manifest of an earlier run of this command
        self.created: list[Path] = []  # folders this run made (removed again on failure)
        self.committed = False

    @classmethod
    def open(cls, args, command: str) -> "OutputDir":
        """Check `args.out` (and `args.force`) for `command`; the folder is staged when
        the `with` is entered (`_stage`).

        **Raises:** `UsageError` (exit 2) for a file or a non-empty folder that is not this
        command's own output, without `--force` (an unwritable path: on entering)."""
        from . import UsageError

        dest = Path(args.out)
        out = cls(dest, command, getattr(args, "argv", None), bool(getattr(args, "force", False)))
        if dest.exists() or dest.is_symlink():
            if not dest.is_dir():
                raise UsageError(f"--out {dest} exists and is not a directory")
            try:
                foreign, out.previous = _foreign_entries(dest, command)
            except OSError as err:
                raise UsageError(f"--out {dest} cannot be read: {err.strerror or err}") from None
            if foreign and not out.force:
                other = read_manifest(dest)
                if other is not None and other.get("command") != command:
                    what = f"holds the output of `jaxsnake {other.get('command')}`"
                else:
                    shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
                    what = (
                        f"is not empty and holds files that `jaxsnake {command}` did not write, "
                        f"or that changed since ({shown})"
                    )
                raise UsageError(f"--out {dest} {what}; use --force to write there anyway, or another folder")
        return out

    def _stage(self) -> None:
        """Make the missing folders of `dest` and the staging folder inside it, with
        SIGINT held until each is recorded (and so removed again on failure).

        **Raises:** `UsageError` (exit 2) where they cannot be made."""
        from . import UsageError

        try:
            with _sigint_held():
                missing = []
                p = self.dest
                while not (p.exists() or p.is_symlink()):
                    missing.append(p)
                    p = p.parent
                for folder in reversed(missing):
                    folder.mkdir()
                    self.created.append(folder)
                self.staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=self.dest))
        except OSError as err:
            self._cleanup()
            raise UsageError(f"--out {self.dest} is not writable: {err.strerror or err}") from None

    def __truediv__(self, name: str) -> Path:
        if self.staging is None or self.committed:
            raise RuntimeError("the output folder is not open for writing")
        if Path(name).name != name or name in (MANIFEST, "", ".", ".."):
            raise ValueError(f"output files are plain names other than {MANIFEST}, got {name!r}")
        return self.staging / name

    def __enter__(self) -> "OutputDir":
        # Record every SIGINT before raising it: a KeyboardInterrupt raised inside a
        # callback that Python ignores exceptions of (e.g. JAX's gc callback) is lost, and
        # then commit() still refuses to swap in the new output.
        if threading.current_thread() is threading.main_thread():

            def interrupted(signum, frame):
                self.interrupts.append(signum)
                raise KeyboardInterrupt

            def unraisable(info):
                # The swallowed interrupt is recorded above; Python's "Exception ignored"
                # report of it would break the one-line message.
                if not isinstance(info.exc_value, KeyboardInterrupt):
                    self.previous_hook(info)

            self.previous_hook, sys.unraisablehook = sys.unraisablehook, unraisable
            self.previous_handler = signal.signal(signal.SIGINT, interrupted)
        # Staged only once the handler is in place: a SIGINT between the staging folder's
        # creation and `__enter__` left that folder behind, with a bare "interrupted".
        try:
            self._stage()
        except BaseException:
            if not self.__exit__(*sys.exc_info()):
                raise
        return self

    def __exit__(self, kind, err, tb):
        if self.previous_handler is not None:
            signal.signal(signal.SIGINT, self.previous_handler)
            sys.unraisablehook = self.previous_hook
            self.previous_handler = None
        if self.committed:
            if kind is not None and issubclass(kind, KeyboardInterrupt):
                raise KeyboardInterrupt(f"--out {self.dest} holds the complete new output") from None
            return False
        self._cleanup()
        if kind is not None and issubclass(kind, KeyboardInterrupt):
            raise KeyboardInterrupt(f"--out {self.dest} was left as it was") from None
        return False

    def _cleanup(self) -> None:
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
        for folder in reversed(self.created):
            try:
                folder.rmdir()  # only if still empty
            except OSError:
                break
        self.created = []

    def commit(self, status: str = "success", detail: str = "", exit_code: int = 0) -> Path:
        """Move every staged file into `dest`, then write `manifest.json` (last). SIGINT
        is held back until this is done. Returns the manifest's path.

        **Raises:** `OSError` on an I/O failure (exit 3)."""
        from .._version import __version__

        if self.staging is None or self.committed:
            raise RuntimeError("commit() once, on an open output folder")
        if self.interrupts:  # an interrupt that was swallowed on its way up
            raise KeyboardInterrupt
        names = sorted(p.name for p in self.staging.iterdir() if p.is_file())
        files = {name: file_digest(self.staging / name) for name in names}
        manifest = {
            "format": FORMAT,
            "command": self.command,
            "argv": self.argv,
            "version": __version__,
            "status": status,
            "detail": detail,
            "exit_code": int(exit_code),
            "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "files": files,
        }
        staged_manifest = self.staging / MANIFEST
        staged_manifest.write_text(json.dumps(manifest, indent=2) + "\n")
        stale = [] if self.previous is None else sorted(set(self.previous["files"]) - set(files))
        with _sigint_held():
            # From here the folder has no manifest until the last rename: a crash in
            # between (power loss, SIGKILL) leaves it recognisably incomplete.
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.dest / MANIFEST)
            for name in names:
                os.replace(self.staging / name, self.dest / name)
            for name in stale:  # the earlier run's own files, only if still unchanged
                path = self.dest / name
                with contextlib.suppress(OSError):
                    want = self.previous["files"][name]
                    if path.is_file() and file_digest(path) == {
                        "size": want.get("size"),
                        "sha256": want.get("sha256"),
                    }:
                        os.unlink(path)
            os.replace(staged_manifest, self.dest / MANIFEST)
            self.committed = True
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
        return self.dest / MANIFEST
