"""How an experiment meets a user in MLflow's web UI: its type and a saved runs view.

:class:`nlsysid.tracking.MLflowTracker` gives every experiment it creates the tags of
:func:`experiment_tags`, read by the UI of the pinned MLflow (3.18):

* ``mlflow.experimentKind = custom_model_development``: the experiment's type,
  "Machine learning" in the UI's type selector (the GenAI type is
  ``genai_development``). The 3.18 UI opens an experiment on the tab of the *workflow*
  chosen by the sidebar's "GenAI | Model training" switch (the browser remembers it;
  the URL's ``workflowType`` overrides it), GenAI until a user changes it, not by this
  tag; :func:`runs_url` asks for the model-training workflow, which opens on the runs.
* ``mlflow.sharedViewState.<VIEW_ID>``: a saved view of the runs table, the UI's own
  "Views" feature, whose columns are :data:`COLUMNS` (plant, excitation, method,
  protocol, seed, ``test/rmse``, ``canm/delta0``). The UI has no per-experiment default
  columns: a first visit shows Source, Models and Dataset, and each browser keeps its
  own choice. The view is listed under "Views" and opened by :func:`runs_url`.
"""

from __future__ import annotations

import json
import time
from urllib.parse import quote

#: the experiment tag that holds the experiment's type, and our type
KIND_TAG = "mlflow.experimentKind"
KIND = "custom_model_development"
#: the prefix of a saved view's experiment tag (the rest is the view's id)
VIEW_TAG_PREFIX = "mlflow.sharedViewState."
VIEW_ID = "nlsysid-cells"
VIEW_NAME = "nlsysid: cells and scores"
#: the run tags and metrics the saved view shows, in order
RUN_TAGS = ("plant", "excitation", "method", "protocol", "seed")
RUN_METRICS = ("test/rmse", "canm/delta0")
#: the UI's column keys: ``<type>.`<name>``` (types: attributes, params, metrics, tags)
COLUMNS = (
    *(f"tags.`{t}`" for t in RUN_TAGS),
    *(f"metrics.`{m}`" for m in RUN_METRICS),
)


def view_state() -> dict[str, object]:
    """The saved view's state: the runs table's columns and order (newest first)."""
    return {
        "selectedColumns": list(COLUMNS),
        "orderByKey": "attributes.start_time",
        "orderByAsc": False,
    }


def experiment_tags(now_ms: int | None = None) -> dict[str, str]:
    """The tags a new experiment gets: its type and the saved runs view.

    Parameters
    ----------
    now_ms : int, optional
        The view's creation time shown in the UI [ms since the epoch]; default now.
    """
    now = int(time.time() * 1000) if now_ms is None else int(now_ms)
    # the UI's saved-view envelope: name, times, and the state as a JSON string
    envelope = {
        "name": VIEW_NAME,
        "createdAt": now,
        "updatedAt": now,
        "state": json.dumps(view_state()),
    }
    return {KIND_TAG: KIND, VIEW_TAG_PREFIX + VIEW_ID: json.dumps(envelope)}


def runs_url(base_url: str, experiment_id: str) -> str:
    """The UI page of an experiment's runs in the saved view, model-training workflow.

    Examples
    --------
    >>> runs_url("http://127.0.0.1:5000", "1")
    'http://127.0.0.1:5000/#/experiments/1/runs?workflowType=machine_learning&viewStateShareKey=nlsysid-cells'
    """
    return (
        f"{base_url.rstrip('/')}/#/experiments/{quote(str(experiment_id))}/runs"
        f"?workflowType=machine_learning&viewStateShareKey={VIEW_ID}"
    )


def compare_url(base_url: str, experiment_id: str, run_ids: list[str]) -> str:
    """The UI page comparing runs of one experiment (params, metrics, tags side by side)."""
    runs = quote(json.dumps(list(run_ids)))
    exps = quote(json.dumps([str(experiment_id)]))
    return f"{base_url.rstrip('/')}/#/compare-runs?runs={runs}&experiments={exps}"
