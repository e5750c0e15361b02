# MLflow tracking (default). Serve the UI on the default store:
#   .venv/bin/mlflow ui --backend-store-uri sqlite:///outputs/mlflow.db --host 127.0.0.1 --port 5000
backend: mlflow
uri: sqlite:///outputs/mlflow.db   # or http://host:port of an `mlflow server`
experiment: ${oc.select:ai.training.task.name,${ai.training.backend}}   # the task; backend=lerobot: "lerobot"
run_name: ""
