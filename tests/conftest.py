import os
import subprocess
import warnings
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("D2RL_THREADS", "1")

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent
NO_CLEAN_CHECK = "D2RL_NO_CLEAN_CHECK"
"""Set (to anything) to skip `repository_stays_clean`, e.g. while someone else edits the same working tree."""


@pytest.fixture
def tmp_uri(tmp_path):
    return f"sqlite:///{tmp_path / 'mlflow.db'}"


def repo_dirt(root: Path) -> dict[str, tuple] | None:
    """Every path `git status` lists in the checkout at `root` (untracked files one by one; what .gitignore ignores
    left out), mapped to its status letters and the file's size and mtime, so that a test which edits an
    already-dirty file shows too. None when `root` is not the top of a git checkout (an unpacked tarball, or a
    folder inside some other repository) or git cannot run."""
    def git(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, timeout=120)

    try:
        top = git("rev-parse", "--show-toplevel")
        if top.returncode or Path(os.fsdecode(top.stdout.strip())).resolve() != root.resolve():
            return None
        status = git("status", "--porcelain=v1", "-z", "--untracked-files=all")
    except (OSError, subprocess.TimeoutExpired):
        return None
    if status.returncode:
        return None
    dirt, entries = {}, iter(status.stdout.split(b"\0"))
    for entry in entries:
        if not entry:
            continue
        code, path = entry[:2].decode(), os.fsdecode(entry[3:])
        if code[0] in "RC":  # a rename or copy: the next entry is its origin
            next(entries, None)
        try:
            st = (root / path).stat()
            dirt[path] = (code, st.st_size, st.st_mtime_ns)
        except OSError:  # deleted
            dirt[path] = (code, None, None)
    return dirt


def new_dirt(before: dict[str, tuple], after: dict[str, tuple]) -> list[str]:
    """Paths dirty after the session that were clean before it, or dirty then and changed since: the test run's
    own, whatever state the checkout started in."""
    return sorted(p for p, state in after.items() if before.get(p) != state)


@pytest.fixture(scope="session", autouse=True)
def sb3_logs_in_the_session_tmp(tmp_path_factory):
    """SB3's `learn()` without a logger of its own makes an empty /tmp/SB3-<date> folder each time, and nothing
    removes it: point SB3 at one folder inside pytest's own temporary directory (subprocesses inherit it)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3-logs")))
        yield


@pytest.fixture(scope="session", autouse=True)
def repository_stays_clean():
    """A test writes under tmp_path, never into the repository: after the session, `git status` must list nothing
    that it did not list before (a stray `None.init-lock` once sat at the root, committed). From a clean checkout
    (a fresh clone, CI) a path left behind is an error at the teardown of the session's last test. From a dirty
    one, someone is editing the tree, and their edits during the run cannot be told from the run's own, so the
    same list comes as a warning."""
    before = None if os.environ.get(NO_CLEAN_CHECK) else repo_dirt(ROOT)
    yield
    if before is None:
        return
    after = repo_dirt(ROOT)
    left = new_dirt(before, after) if after is not None else []
    if not left:
        return
    msg = (f"the test run left {len(left)} path(s) new or changed in the repository ({ROOT}), by `git status "
           "--porcelain --untracked-files=all` against its state when the session began: "
           f"{', '.join(left)}. A test must write under tmp_path.")
    if before:
        warnings.warn(pytest.PytestWarning(f"{msg} (The checkout was already dirty, so these may be someone else's "
                                           f"edits made during the run; {NO_CLEAN_CHECK}=1 skips the check.)"),
                      stacklevel=1)
    else:
        pytest.fail(msg, pytrace=False)
