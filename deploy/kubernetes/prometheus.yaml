# Prometheus scraping /metrics of every grasplab pod (found through the Kubernetes API), with the
# admin token of the Secret grasplab-tokens. prometheus.yml below is deploy/prometheus/prometheus.yml
# (the test holds them equal).
apiVersion: v1
kind: ConfigMap
metadata:
  name: grasplab-prometheus
  labels:
    app.kubernetes.io/name: grasplab-prometheus
data:
  prometheus.yml: |
    # Prometheus scrape configuration for grasplab (docs/deploy.md). grasplab's /metrics needs a
    # token with the admin scope: the Secret grasplab-tokens holds it as prometheus-token, mounted at
    # /etc/prometheus/grasplab/. Pods are found through the Kubernetes API by their labels.
    global:
      scrape_interval: 15s
    scrape_configs:
      - job_name: grasplab-store
        metrics_path: /metrics
        authorization:
          type: Bearer
          credentials_file: /etc/prometheus/grasplab/prometheus-token
        kubernetes_sd_configs:
          - role: pod
        relabel_configs:
          - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_name, __meta_kubernetes_pod_label_app_kubernetes_io_component]
            regex: grasplab;store
            action: keep
          - source_labels: [__meta_kubernetes_pod_container_port_number]
            regex: "8080"
            action: keep
          - source_labels: [__meta_kubernetes_pod_name]
            target_label: pod
      - job_name: grasplab-inference
        metrics_path: /metrics
        authorization:
          type: Bearer
          credentials_file: /etc/prometheus/grasplab/prometheus-token
        kubernetes_sd_configs:
          - role: pod
        relabel_configs:
          - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_name, __meta_kubernetes_pod_label_app_kubernetes_io_component]
            regex: grasplab;inference
            action: keep
          - source_labels: [__meta_kubernetes_pod_container_port_number]
            regex: "8080"
            action: keep
          - source_labels: [__meta_kubernetes_pod_name]
            target_label: pod
---
apiVersion: v1
kind: ServiceAccount
metadata:
  name: grasplab-prometheus
---
apiVersion: rbac.authorization.k8s.io/v1
kind: Role
metadata:
  name: grasplab-prometheus
rules:
  - apiGroups: [""]
    resources: ["pods"]
    verbs: ["get", "list", "watch"]
---
apiVersion: rbac.authorization.k8s.io/v1
kind: RoleBinding
metadata:
  name: grasplab-prometheus
roleRef:
  apiGroup: rbac.authorization.k8s.io
  kind: Role
  name: grasplab-prometheus
subjects:
  - kind: ServiceAccount
    name: grasplab-prometheus
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: grasplab-prometheus
  labels:
    app.kubernetes.io/name: grasplab-prometheus
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: grasplab-prometheus
  template:
    metadata:
      labels:
        app.kubernetes.io/name: grasplab-prometheus
    spec:
      serviceAccountName: grasplab-prometheus
      containers:
        - name: prometheus
          image: prom/prometheus:v3.5.0
          args: ["--config.file=/etc/prometheus/prometheus.yml"]
          ports:
            - name: web
              containerPort: 9090
          volumeMounts:
            - name: config
              mountPath: /etc/prometheus/prometheus.yml
              subPath: prometheus.yml
            - name: token
              mountPath: /etc/prometheus/grasplab
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: grasplab-prometheus
        - name: token
          secret:
            secretName: grasplab-tokens
            items:
              - key: prometheus-token
                path: prometheus-token
