# API tokens (grasplab serve --tokens): replace every secret before applying (at least 16
# characters each; `openssl rand -hex 24`). Robot cells get `infer`, annotators `annotate`,
# Prometheus `admin` (for /metrics) — the same secret is its prometheus-token.
apiVersion: v1
kind: Secret
metadata:
  name: grasplab-tokens
  labels:
    app.kubernetes.io/name: grasplab
type: Opaque
stringData:
  tokens.toml: |
    [[token]]
    name = "cell"
    secret = "CHANGE-ME-cell-0123456789"
    scopes = ["infer"]

    [[token]]
    name = "annotator"
    secret = "CHANGE-ME-annotator-0123456789"
    scopes = ["annotate"]

    [[token]]
    name = "prometheus"
    secret = "CHANGE-ME-prometheus-0123456789"
    scopes = ["admin"]
  prometheus-token: CHANGE-ME-prometheus-0123456789
