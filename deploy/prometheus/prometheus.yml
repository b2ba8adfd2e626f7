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
