"""The tracking store migrated while the sweep is checked (a new SQLite store only)."""

import logging
import os
import threading
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from nlsysid.store_locks import lock_file, schema_lock

log = logging.getLogger("hydra_plugins.nlsysid_sweeper.nlsysid_sweeper")


def _migrate_store(tracking: dict[str, Any], uri: str) -> None:
    """Create and migrate the store at ``uri`` (the ``tracking`` config's tracker)."""
    from hydra.utils import instantiate

    instantiate(tracking, tracking_uri=uri).prepare()


class _EarlyStore:
    """Migrate a not yet existing SQLite store meanwhile, into a temporary file.

    With a running fork server the migration runs in a process forked from it (mlflow is
    imported there already, and the migration then takes no time from this process's
    interpreter lock, which the check needs); otherwise in a thread here. :meth:`finish`
    renames the file into place (``keep``, and if no store appeared meanwhile, checked
    under the store's schema lock, :mod:`nlsysid.store_locks`) or removes it. Any failure only means the store is migrated later, as usual.
    """

    def __init__(self, config: DictConfig, fork_server: bool = False) -> None:
        self.tmp: Path | None = None
        self.db: Path | None = None
        self.thread: threading.Thread | None = None
        self.ok = False
        try:
            uri = str(config.tracking.tracking_uri)
            tracking = OmegaConf.to_container(config.tracking, resolve=True)
        except Exception:
            return
        if not uri.startswith("sqlite:///") or not isinstance(tracking, dict):
            return
        db = Path(uri[len("sqlite:///") :])
        if db.exists() or (not db.parent.exists() and not _mkdir(db.parent)):
            return
        self.db = db
        self.tmp = db.with_name(f".{db.name}.{os.getpid()}.tmp")
        args = (tracking, f"sqlite:///{self.tmp}")

        def migrate() -> None:
            try:
                if fork_server:
                    import multiprocessing as mp

                    # start() waits (off the lock) until the server has its imports
                    proc = mp.get_context("forkserver").Process(
                        target=_migrate_store, args=args, daemon=True
                    )
                    proc.start()
                    proc.join()
                    self.ok = proc.exitcode == 0
                else:
                    _migrate_store(*args)
                    self.ok = True
            except Exception as exc:  # the store is migrated later, as usual
                log.debug("early store migration failed: %s", exc)

        self.thread = threading.Thread(
            target=migrate, name="migrate-store", daemon=True
        )
        self.thread.start()

    def finish(self, keep: bool) -> bool:
        """True if the migrated store (and its experiment) is now in place."""
        if self.thread is None or self.tmp is None or self.db is None:
            return False
        self.thread.join()
        # the migration locked its own temporary store: nobody else opens that one
        lock_file(self.tmp).unlink(missing_ok=True)
        # under the lock: another sweep may be creating the same store right now
        with schema_lock(self.db):
            if keep and self.ok and not self.db.exists():
                os.replace(self.tmp, self.db)
                return True
        self.tmp.unlink(missing_ok=True)
        return False


def _mkdir(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return True
