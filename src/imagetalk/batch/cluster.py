"""The Ray engine: one actor per CPU of the cluster, each warming its models once, fed by ``ray.wait``.

Ray schedules, restarts nothing by itself (``max_restarts=0``) and moves only small values: a job
goes out as a :class:`~imagetalk.batch.work.Task` of strings and comes back as an
:class:`~imagetalk.batch.work.Outcome`; the video itself is written by the actor straight into the
``--out`` folder, which therefore must be storage every node shares (NFS, a mounted bucket...). At the
start every actor proves it: it reads a file the driver has just written there, and writes one the
driver reads back; and it reports its Image Talk version, which must be the driver's.

Token authentication (``RAY_AUTH_MODE=token`` with ``RAY_AUTH_TOKEN``, ``RAY_AUTH_TOKEN_PATH`` or
``~/.ray/auth_token``) is Ray's own: ``ray.init`` reads those from the environment like ``ray`` does.
"""

from __future__ import annotations

import logging
import os
import secrets
from pathlib import Path

from imagetalk import __version__
from imagetalk.batch.local import LostWorker
from imagetalk.batch.work import Outcome, Task, run_task, warm_up, worker_name
from imagetalk.errors import OutputError, SettingsError

__all__ = ["RayEngine", "Renderer"]


def _ray():
    try:
        import ray
    except ImportError:
        raise SettingsError("--ray needs Ray on this machine and the cluster: pip install 'imagetalk[ray]'") from None
    return ray


class Renderer:
    """The actor's body: models loaded once (:meth:`warm`), then one job per :meth:`run` call."""

    def hello(self, probe: str, token: str) -> dict[str, object]:
        """This worker's version and name, and whether it shares the out folder with the driver."""
        path = Path(probe)
        try:
            sees = path.read_text(encoding="ascii") == token
        except OSError:
            sees = False
        written = path.with_name(f"{path.name}.{os.getpid()}")
        try:
            written.write_text(token, encoding="ascii")
        except OSError as error:
            return {"version": __version__, "worker": worker_name(), "sees": sees, "written": "",
                    "error": error.strerror}
        return {"version": __version__, "worker": worker_name(), "sees": sees, "written": str(written), "error": ""}

    def warm(self, speak: bool = True) -> None:
        """Load the pipeline, the face finder, the default voice and the renderer (Ray already gives one thread)."""
        warm_up(one_thread=False, speak=speak)

    def run(self, task: Task) -> Outcome:
        """Run one job (:func:`imagetalk.batch.work.run_task`)."""
        return run_task(task)


class RayEngine:
    """Run tasks on Ray actors, one per CPU of the cluster (or ``workers``).

    Parameters
    ----------
    address : str
        ``auto`` (the cluster this machine is part of) or ``HOST:PORT`` of the head.
    workers : int or None
        How many actors; the cluster's CPUs by default (no more: each takes one CPU).
    out_dir : Path
        The ``--out`` folder, checked to be shared with every actor.
    speak : bool
        Warm the voice and the renderer too (not for a dry run).
    """

    name = "ray"

    def __init__(self, address: str, workers: int | None, out_dir: Path, speak: bool = True) -> None:
        self._ray = ray = _ray()
        self._speak = speak
        try:
            ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise SettingsError(f"cannot join the Ray cluster at {address!r} ({first}); start one with 'ray "
                                "start --head', or check the address (and RAY_AUTH_TOKEN with token "
                                "authentication)") from None
        cpus = int(ray.cluster_resources().get("CPU", 0))
        self.workers = max(1, min(workers or cpus, cpus))
        self._actor_class = ray.remote(num_cpus=1, max_restarts=0)(Renderer)
        self._actors = [self._actor_class.remote() for _ in range(self.workers)]
        self._owner: dict[object, tuple[int, object]] = {}  # each task's actor, and its place in _actors
        self._load = [0] * self.workers
        try:
            self._check(out_dir)
        except BaseException:
            self.close(cancel=True)
            raise
        for actor in self._actors:
            actor.warm.remote(self._speak)  # before any job: an actor runs its calls in order

    def _check(self, out_dir: Path) -> None:
        ray = self._ray
        token = secrets.token_hex(8)
        probe = out_dir / f".imagetalk-probe-{token}"
        probe.write_text(token, encoding="ascii")
        try:
            try:
                answers = ray.get([actor.hello.remote(str(probe), token) for actor in self._actors], timeout=300)
            except (ray.exceptions.RayActorError, ray.exceptions.RayTaskError) as error:
                raise SettingsError(f"the Ray workers cannot start Image Talk ({str(error).splitlines()[0]}); "
                                    f"install imagetalk {__version__} on every node, or give Ray a runtime_env "
                                    "that does") from None
            for answer in answers:
                if answer["version"] != __version__:
                    raise SettingsError(f"the Ray worker {answer['worker']} has Image Talk {answer['version']} "
                                        f"and this machine {__version__}; install the same version on every node")
                if not answer["sees"] or not answer["written"] or not Path(str(answer["written"])).exists():
                    raise OutputError(f"the Ray worker {answer['worker']} does not share the --out folder "
                                      f"{str(out_dir)!r} with this machine; give a folder on storage every node "
                                      "mounts at the same path (NFS, a shared disk)")
        finally:
            for leftover in out_dir.glob(f".imagetalk-probe-{token}*"):
                leftover.unlink(missing_ok=True)

    @property
    def capacity(self) -> int:
        """How many jobs to keep in flight: two per actor, so none waits for the driver between jobs."""
        return 2 * self.workers

    def submit(self, task: Task):
        """Send one task to the least busy actor; returns its object ref."""
        index = min(range(len(self._actors)), key=self._load.__getitem__)
        actor = self._actors[index]
        ref = actor.run.remote(task)
        self._owner[ref] = index, actor
        self._load[index] += 1
        return ref

    def wait(self, handles: list) -> list[tuple[object, Outcome | LostWorker]]:
        """Block until one task ends (``ray.wait``); its :class:`Outcome`, or :class:`LostWorker`."""
        ray = self._ray
        ready, _ = ray.wait(handles, num_returns=1)
        results: list[tuple[object, Outcome | LostWorker]] = []
        for ref in ready:
            index, actor = self._owner.pop(ref)
            self._load[index] -= 1
            try:
                results.append((ref, ray.get(ref)))
            except (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError, ray.exceptions.ObjectLostError,
                    ray.exceptions.NodeDiedError) as error:
                results.append((ref, LostWorker(type(error).__name__)))
                self._replace(index, actor)
        return results

    def _replace(self, index: int, dead: object) -> None:
        """A new actor in the dead one's place (once: its other tasks fail the same way, later)."""
        if self._actors[index] is not dead:
            return
        fresh = self._actor_class.remote()
        fresh.warm.remote(self._speak)
        self._actors[index] = fresh

    def close(self, cancel: bool = False) -> None:
        """Let the actors go (``cancel``: kill them now, jobs under way included) and leave the cluster."""
        ray = self._ray
        for actor in self._actors:
            ray.kill(actor, no_restart=True)
        ray.shutdown()
