"""The MLflow UI as a user meets it: a real ``mlflow server`` on a temporary store, read
in a real headless Chromium (Debian's package) through the DevTools protocol.

The browser tests start a server and a browser (tens of seconds): they are marked
``slow`` and ``server`` and skip when Chromium or ``websocket-client`` is absent;
``.ci/run`` installs Chromium and runs them. The tag tests are fast and always run.

Also a script, for the README's screenshot of the runs page::

    python tests/test_mlflow_ui.py --store results/replication/mlflow.db \\
        --experiment paper --out docs/mlflow_runs.png
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from nlsysid import mlflow_ui
from nlsysid.tracking import MLflowTracker
from tests import mlflow_server as servers

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
NO_CHROMIUM = "no Chromium (apt-get install chromium)"
#: two tiny runs: (run name, tags, metrics); the metric values are what the pages show
RUNS = (
    (
        "cstr-prbs-ksindyc-s0",
        {"method": "ksindyc", "seed": "0"},
        {"test/rmse": 0.0123457, "canm/delta0": 0.271828},
    ),
    (
        "cstr-prbs-n3arx-s1",
        {"method": "n3arx", "seed": "1"},
        {"test/rmse": 0.0987654, "canm/delta0": 0.314159},
    ),
)
CELL = {"plant": "cstr", "excitation": "prbs", "protocol": "holdout", "status": "ok"}
#: the close buttons of panels that would cover the runs table in the screenshot
PANELS = (
    "mlflow.assistant.chat_panel.close",
    "mlflow.experiment_page.shared_view.dismiss",
)
#: how the compare view prints a metric (3 decimals) and its raw value (the plot)
SHOWN = ("0.012", "0.099", "0.272", "0.314")


# ---------------------------------------------------------------------------- browser


class Chromium:
    """A headless Chromium driven over the DevTools protocol (one page)."""

    def __init__(self, exe: str, width: int = 1700, height: int = 900) -> None:
        import websocket

        self.profile = tempfile.mkdtemp(prefix="nlsysid-chromium-")
        port = servers.free_port()
        self.proc = subprocess.Popen(
            [
                exe,
                "--headless",
                "--no-sandbox",  # CI runs as root, where Chromium's sandbox refuses
                "--disable-gpu",
                "--no-first-run",
                f"--remote-debugging-port={port}",
                f"--user-data-dir={self.profile}",
                f"--window-size={width},{height}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        pages: list[dict] = []

        def listed() -> bool:
            raw = servers.get(f"http://127.0.0.1:{port}/json")
            pages[:] = [] if raw is None else json.loads(raw)
            return any(p.get("type") == "page" for p in pages)

        servers.wait_for(listed, 60, "Chromium's DevTools endpoint")
        page = next(p for p in pages if p.get("type") == "page")
        self.ws = websocket.create_connection(
            page["webSocketDebuggerUrl"], timeout=60, suppress_origin=True
        )
        self._id = 0
        self.call("Page.enable")

    def call(self, method: str, **params: object) -> dict:
        """One DevTools command; its result (events in between are dropped)."""
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def goto(self, url: str) -> None:
        self.call("Page.navigate", url=url)

    def text(self) -> str:
        """The page's visible text."""
        r = self.call(
            "Runtime.evaluate",
            expression="document.body ? document.body.innerText : ''",
            returnByValue=True,
        )
        return str(r.get("result", {}).get("value") or "")

    def wait_for_text(self, needles: tuple[str, ...], timeout: float = 60) -> str:
        """The page's text once it shows every needle (AssertionError naming the
        missing ones, and what the page said, on timeout)."""
        deadline = time.monotonic() + timeout
        while True:
            text = self.text()
            missing = [n for n in needles if n not in text]
            if not missing:
                return text
            if time.monotonic() > deadline:
                raise AssertionError(
                    f"the page lacks {missing} after {timeout:g} s; it shows:\n"
                    + text[:1500]
                )
            time.sleep(0.5)

    def click(self, selector: str) -> bool:
        """Click the first element matching a CSS selector; whether there was one."""
        js = f"(e => e ? (e.click(), true) : false)(document.querySelector({json.dumps(selector)}))"
        r = self.call("Runtime.evaluate", expression=js, returnByValue=True)
        return bool(r.get("result", {}).get("value"))

    def screenshot(self, path: Path) -> None:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path.write_bytes(base64.b64decode(data))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.ws.close()
        servers.stop(self.proc)
        shutil.rmtree(self.profile, ignore_errors=True)


# ---------------------------------------------------------------------------- server


def mlflow_server(db: Path, log: Path):
    """A real ``mlflow server`` on the SQLite store ``db``; yields its URL."""
    return servers.running(db, log)


def _store(path: Path, template: Path, runs: tuple = RUNS) -> str:
    """A store holding the experiment ``paper`` with ``runs``, written by the tracker."""
    path.write_bytes(template.read_bytes())
    tracker = MLflowTracker(
        f"sqlite:///{path}", "paper", artifact_location=str(path.parent / "art")
    )
    tracker.prepare()
    for name, tags, metrics in runs:
        tracker.start_run(name, {**CELL, **tags})
        tracker.log_metrics(metrics)
        tracker.end_run()
    return tracker.experiment_id


def check_compare_view(browser: Chromium, url: str, timeout: float = 60) -> str:
    """Open the compare view of the experiment ``paper``'s runs on the server ``url``
    and find their metrics on the page; the page's text. AssertionError if the store
    has fewer than two runs or the page does not show them."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(url)
    exp = client.get_experiment_by_name("paper")
    runs = [] if exp is None else client.search_runs([exp.experiment_id])
    ids = [r.info.run_id for r in runs]
    eid = "0" if exp is None else exp.experiment_id
    browser.goto(mlflow_ui.compare_url(url, eid, ids))
    return browser.wait_for_text(
        ("Comparing 2 Runs", "test/rmse", "canm/delta0", *SHOWN), timeout=timeout
    )


# ---------------------------------------------------------------------------- tests


def test_a_new_experiment_gets_the_ui_type_and_the_saved_view(tmp_path, migrated_db):
    from mlflow.tracking import MlflowClient

    eid = _store(tmp_path / "mlflow.db", migrated_db, runs=())
    tags = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}").get_experiment(eid).tags
    assert tags[mlflow_ui.KIND_TAG] == "custom_model_development"
    view = json.loads(tags[mlflow_ui.VIEW_TAG_PREFIX + mlflow_ui.VIEW_ID])
    assert view["name"] == mlflow_ui.VIEW_NAME and isinstance(view["createdAt"], int)
    assert json.loads(view["state"])["selectedColumns"] == [
        "tags.`plant`",
        "tags.`excitation`",
        "tags.`method`",
        "tags.`protocol`",
        "tags.`seed`",
        "metrics.`test/rmse`",
        "metrics.`canm/delta0`",
    ]


def test_an_existing_experiment_keeps_its_tags(tmp_path, migrated_db):
    from mlflow.tracking import MlflowClient

    db = tmp_path / "mlflow.db"
    db.write_bytes(migrated_db.read_bytes())
    client = MlflowClient(f"sqlite:///{db}")
    eid = client.create_experiment("paper", tags={"mine": "yes"})
    assert MLflowTracker(f"sqlite:///{db}", "paper").experiment_id == eid
    assert mlflow_ui.KIND_TAG not in client.get_experiment(eid).tags


@pytest.fixture(scope="module")
def browser() -> Iterator[Chromium]:
    pytest.importorskip("websocket", reason="websocket-client is not installed")
    if CHROMIUM is None:
        pytest.skip(NO_CHROMIUM)
    b = Chromium(CHROMIUM)
    try:
        yield b
    finally:
        b.close()


@pytest.fixture(scope="module")
def ui(tmp_path_factory, migrated_db) -> Iterator[tuple[str, str]]:
    """A server on a store with the two runs: (URL, the experiment's id)."""
    root = tmp_path_factory.mktemp("ui")
    eid = _store(root / "mlflow.db", migrated_db)
    with mlflow_server(root / "mlflow.db", root / "server.log") as url:
        yield url, eid


@pytest.mark.slow
@pytest.mark.server
@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_compare_view_shows_both_runs_metrics(browser, ui):
    url, _ = ui
    text = check_compare_view(browser, url)
    assert "cstr-prbs-ksindyc-s0" in text and "cstr-prbs-n3arx-s1" in text


@pytest.mark.slow
@pytest.mark.server
@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_the_saved_view_opens_on_the_runs_with_our_columns(browser, ui):
    url, eid = ui
    browser.goto(mlflow_ui.runs_url(url, eid))
    text = browser.wait_for_text(
        (
            mlflow_ui.VIEW_NAME,
            "2 matching runs",
            *mlflow_ui.RUN_TAGS,
            *mlflow_ui.RUN_METRICS,
            *("0.0123457", "0.0987654", "holdout", "ksindyc", "n3arx"),
        ),
        timeout=60,
    )
    # the model-training workflow: the runs table, not the GenAI overview
    assert "Send your first trace" not in text


@pytest.mark.slow
@pytest.mark.server
@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_the_compare_check_fails_on_an_empty_store(browser, tmp_path, migrated_db):
    _store(tmp_path / "mlflow.db", migrated_db, runs=())
    server = mlflow_server(tmp_path / "mlflow.db", tmp_path / "server.log")
    with server as url, pytest.raises(AssertionError, match="the page lacks"):
        check_compare_view(browser, url, timeout=15)


# ---------------------------------------------------------------------------- script


def main(argv: list[str] | None = None) -> int:
    """Screenshot an experiment's runs page in the saved view (the README's image)."""
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--store", type=Path, required=True, help="an MLflow SQLite file")
    ap.add_argument("--experiment", default="paper")
    ap.add_argument("--out", type=Path, required=True, help="the PNG to write")
    ap.add_argument("--width", type=int, default=1500)
    ap.add_argument("--height", type=int, default=720)
    a = ap.parse_args(argv)
    if CHROMIUM is None:
        print("no Chromium: apt-get install chromium", file=sys.stderr)
        return 2
    from mlflow.tracking import MlflowClient

    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "mlflow.db"  # a copy: the store itself is never written
        shutil.copyfile(a.store, db)
        client = MlflowClient(f"sqlite:///{db}")
        exp = client.get_experiment_by_name(a.experiment)
        if exp is None:
            print(f"no experiment {a.experiment!r} in {a.store}", file=sys.stderr)
            return 2
        for k, v in mlflow_ui.experiment_tags().items():  # a store from before them
            client.set_experiment_tag(exp.experiment_id, k, v)
        with mlflow_server(db, Path(tmp) / "server.log") as url:
            b = Chromium(CHROMIUM, a.width, a.height)
            try:
                b.goto(mlflow_ui.runs_url(url, exp.experiment_id))
                b.wait_for_text(("matching runs", "canm/delta0"), timeout=90)
                for panel in PANELS:  # the assistant's chat and the shared-view note
                    b.click(f'[data-component-id="{panel}"]')
                time.sleep(2)  # let the table settle
                b.screenshot(a.out)
            finally:
                b.close()
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
