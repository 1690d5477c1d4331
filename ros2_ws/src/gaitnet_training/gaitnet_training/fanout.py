"""Fan-out of independent work items over processes, for the evaluation grid
(evaluation.runner), the cost-map collector's workers (collect_costmaps.py), the
behaviour-cloning demonstrations (pretrain_bc.py) and the command-tracking batches
(command_tracking.py).

Two backends (`--backend`):
- 'mp' (the default): a local process pool (spawned processes; in this process when there
  is one worker or one item).
- 'ray': Ray actors, on a local Ray instance of `workers` CPUs, or on the cluster that
  `address` names (`ray start --head` on one machine, `ray start --address HEAD:6379` on
  the others, each with this project set up at the same commit).

Each worker process runs `init(*initargs)` once and then `fn(item)` for the items it is
given; the driver gets the results back and writes every output itself. Before a Ray
actor gets work, `identity()` runs in it and in the driver and must agree (the same commit
and checkpoints on every node). `fn` and `init` are sent to Ray by reference, so they must
live in an importable module (not `__main__`).

Signals while Ray works: a SIGINT or SIGTERM that the driver does not ignore is noted and
then handed to the driver's handler between two short waits (a Python handler is called; a
default one becomes KeyboardInterrupt), and the actors are killed: their unfinished items
are lost. With 'mp' the pool's workers ignore SIGINT (the driver stops the pool).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
import math
import signal
import socket
import threading
import time
from typing import Any

BACKENDS = ('mp', 'ray')
RAY_OBJECT_STORE_BYTES = 128 << 20  # a local instance's store: the results are small
RAY_START_TIMEOUT_S = 300.0  # for every actor to run its init
RAY_POLL_S = 0.2  # s between two checks for a signal while Ray works


def check_backend(backend: str, address: str | None) -> str | None:
    """The reason `backend` and `address` do not go together, or None."""
    if backend not in BACKENDS:
        return f'--backend must be one of {", ".join(BACKENDS)}, got {backend!r}'
    if address is not None and backend != 'ray':
        return '--ray-address needs --backend ray'
    return None


def add_arguments(p: Any, what: str, same: str) -> None:
    """--workers, --backend and --ray-address on argparse parser `p`: `what` runs on them
    (e.g. 'the grid'), and `same` is what does not depend on the backend (e.g. 'the rows')."""
    p.add_argument('--workers', type=int, default=1,
                   help='worker processes, or Ray actors with --backend ray (default 1)')
    p.add_argument('--backend', choices=BACKENDS, default='mp',
                   help=f'{what} on a local process pool (mp, the default) or on Ray actors '
                        '(ray: a local Ray instance unless --ray-address names a cluster); '
                        f'{same} the same either way')
    p.add_argument('--ray-address', default=None, metavar='ADDR',
                   help="with --backend ray: the cluster to join (e.g. 'auto' or "
                        "'HEAD_IP:6379'); every node needs this project set up at the same "
                        'commit (checked)')


def _pool_init(init: Callable[..., None] | None, initargs: tuple) -> None:
    # Ctrl-C reaches the whole process group: the driver stops the pool, so the workers
    # ignore it (instead of each printing a traceback).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if init is not None:
        init(*initargs)


class RayWorker:
    """One Ray actor: init(*initargs) once, then fn(item) per call."""

    def __init__(self, init: Callable[..., None] | None, initargs: tuple) -> None:
        if init is not None:
            init(*initargs)

    def identity(self, probe: Callable[[], dict[str, Any]] | None) -> dict[str, Any]:
        return {'host': socket.gethostname(), **(probe() if probe is not None else {})}

    def run(self, fn: Callable[[Any], Any], item: Any) -> Any:
        return fn(item)


def fan_out(fn: Callable[[Any], Any], items: Iterable[Any], workers: int,
            backend: str = 'mp', address: str | None = None,
            init: Callable[..., None] | None = None, initargs: tuple = (),
            ordered: bool = False,
            identity: Callable[[], dict[str, Any]] | None = None) -> Iterator[Any]:
    """fn(item) of every item, as they finish (in the items' order when `ordered`), computed
    in up to `workers` processes of `backend`. A generator: close it to stop the workers."""
    reason = check_backend(backend, address)
    if reason:
        raise ValueError(reason)
    if backend == 'ray' and '__main__' in (getattr(fn, '__module__', ''),
                                           getattr(init, '__module__', '')):
        raise ValueError('fan_out on Ray needs fn and init from an importable module, not '
                         '__main__ (run the command through its training/ script)')
    items = list(items)
    if not items:
        return
    if backend == 'ray':
        yield from _ray(fn, items, workers, address, init, initargs, ordered, identity)
    elif workers == 1 or len(items) == 1:
        if init is not None:
            init(*initargs)
        for item in items:
            yield fn(item)
    else:
        import multiprocessing as mp
        with mp.get_context('spawn').Pool(min(workers, len(items)), initializer=_pool_init,
                                          initargs=(init, initargs)) as pool:
            yield from (pool.imap if ordered else pool.imap_unordered)(fn, items)
            pool.close()  # every item done: the workers exit on their own
            pool.join()  # (a stop before this terminates them on leaving the block)


def _ray(fn: Callable[[Any], Any], items: list[Any], workers: int, address: str | None,
         init: Callable[..., None] | None, initargs: tuple, ordered: bool,
         identity: Callable[[], dict[str, Any]] | None) -> Iterator[Any]:
    import ray

    started = not ray.is_initialized()
    main = threading.current_thread() is threading.main_thread()
    handlers = ({sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)
                 if signal.getsignal(sig) is not signal.SIG_IGN} if main else {})
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                     object_store_memory=RAY_OBJECT_STORE_BYTES)
    # A signal handler that raises inside Ray's C++ waits surfaces as a SystemError (and
    # ray.init installs a SIGTERM handler of its own). While Ray runs, a signal is only
    # noted; the caller's own handler is called between two short waits.
    caught: list[int] = []
    for sig in handlers:
        signal.signal(sig, lambda signum, frame: caught.append(signum))

    def wait(refs: list[Any], num_returns: int, timeout: float) -> list[Any]:
        end = time.monotonic() + timeout
        while True:
            ready, _ = ray.wait(refs, num_returns=num_returns,
                                timeout=min(RAY_POLL_S, max(0.0, end - time.monotonic())))
            if caught:
                for sig, handler in handlers.items():
                    signal.signal(sig, handler)
                if callable(handlers.get(caught[0])):
                    handlers[caught[0]](caught[0], None)  # raises: the run stops
                raise KeyboardInterrupt()
            if len(ready) == num_returns or time.monotonic() >= end:
                return ready

    actors: list[Any] = []
    try:
        actor_cls = ray.remote(num_cpus=1)(RayWorker)
        actors = [actor_cls.remote(init, initargs) for _ in range(min(workers, len(items)))]
        mine = identity() if identity is not None else {}
        idents = [a.identity.remote(identity) for a in actors]
        if len(wait(idents, len(idents), RAY_START_TIMEOUT_S)) < len(idents):
            raise RuntimeError(f'not every Ray worker started in {RAY_START_TIMEOUT_S:.0f} s '
                               '(fewer free CPUs than --workers?)')
        for ident in ray.get(idents):
            theirs = {k: ident.get(k) for k in mine}
            if theirs != mine:
                raise RuntimeError(f'a Ray worker on {ident["host"]} runs {theirs}, this '
                                   f'driver {mine}: check out the same commit and models/ '
                                   'on every node')
        todo = iter(enumerate(items))
        pending: dict[Any, tuple[Any, int]] = {}
        done: dict[int, Any] = {}
        next_out = 0

        def submit(actor: Any) -> None:
            nxt = next(todo, None)
            if nxt is not None:
                pending[actor.run.remote(fn, nxt[1])] = (actor, nxt[0])

        for actor in actors:
            submit(actor)
        while pending:
            (ref,) = wait(list(pending), 1, math.inf)
            actor, index = pending.pop(ref)
            submit(actor)
            result = ray.get(ref)
            if not ordered:
                yield result
                continue
            done[index] = result
            while next_out in done:
                yield done.pop(next_out)
                next_out += 1
    finally:
        for actor in actors:
            ray.kill(actor)
        if started:
            ray.shutdown()
        if not caught:  # else the caller's handler has already taken over
            for sig, handler in handlers.items():
                signal.signal(sig, handler)


__all__ = ['BACKENDS', 'RayWorker', 'add_arguments', 'check_backend', 'fan_out']
