# MLflow with an embedded SQLite store (nothing to start). Browse with
#   mlflow ui --backend-store-uri sqlite:///logs/mlflow.db
_target_: nlsysid.tracking.MLflowTracker
tracking_uri: sqlite:///${paths.log_dir}/mlflow.db
experiment_name: ${task_name}
artifact_location: ${paths.log_dir}/mlartifacts
