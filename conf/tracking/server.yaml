# A shared MLflow tracking server (artifacts are proxied by the server):
#   mlflow server --backend-store-uri sqlite:///mlflow.db --host 127.0.0.1 --port 5000
#   nlsysid-run tracking=server tracking.tracking_uri=http://127.0.0.1:5000
_target_: nlsysid.tracking.MLflowTracker
tracking_uri: http://127.0.0.1:5000
experiment_name: ${task_name}
artifact_location: null
# a dead server costs a bounded wait per call, then a recorded failure (README, "Bad input
# and faults")
http_retries: 3
http_timeout_s: 10
