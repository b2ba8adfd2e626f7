"""The deployment under deploy/ parses and holds together: every Kubernetes manifest is valid
YAML of the expected kinds, the probes and the Prometheus scrape hit routes grasplab serves in
the role each runs, and the ports agree."""

import pathlib
import urllib.error
import urllib.request

import yaml

from conftest import Served

ROOT = pathlib.Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"


def documents():
    docs = []
    for path in sorted((DEPLOY / "kubernetes").glob("*.yaml")):
        docs.extend((path.name, d) for d in yaml.safe_load_all(path.read_text()) if d)
    return docs


def by_kind(kind):
    return {d["metadata"]["name"]: d for _, d in documents() if d["kind"] == kind}


def container(workload):
    (c,) = workload["spec"]["template"]["spec"]["containers"]
    return c


def test_every_manifest_parses_with_kind_and_name():
    docs = documents()
    assert docs
    for name, d in docs:
        assert d.get("apiVersion") and d.get("kind") and d["metadata"].get("name"), name


def test_store_is_one_stateful_instance_with_a_volume_and_inference_a_replicated_set():
    (store,) = by_kind("StatefulSet").values()
    assert store["spec"]["replicas"] == 1
    args = container(store)["args"]
    assert args[0] == "serve" and args[args.index("--role") + 1] == "all"
    mounts = {m["mountPath"] for m in container(store)["volumeMounts"]}
    assert args[args.index("--data") + 1] in mounts
    assert store["spec"]["volumeClaimTemplates"]
    inference = by_kind("Deployment")["grasplab-inference"]
    assert inference["spec"]["replicas"] >= 2
    args = container(inference)["args"]
    assert args[args.index("--role") + 1] == "inference"
    assert container(inference)["readinessProbe"]["httpGet"]["path"] == "/v2/health/ready"
    assert container(inference)["livenessProbe"]["httpGet"]["path"] == "/v2/health/live"


def test_services_select_their_pods_on_the_served_port():
    workloads = {n: w for n, w in {**by_kind("StatefulSet"), **by_kind("Deployment")}.items()
                 if container(w)["args"][:1] == ["serve"]}
    for name, svc in by_kind("Service").items():
        selected = [w for w in workloads.values()
                    if all(w["spec"]["template"]["metadata"]["labels"].get(k) == v
                           for k, v in svc["spec"]["selector"].items())]
        assert selected, f"service {name} selects no pods"
        for w in selected:
            args = container(w)["args"]
            port = int(args[args.index("--bind") + 1].rsplit(":", 1)[1])
            assert any(p["targetPort"] == port for p in svc["spec"]["ports"]), name


def test_prometheus_scrapes_metrics_of_both_roles():
    config = yaml.safe_load((DEPLOY / "prometheus" / "prometheus.yml").read_text())
    jobs = {j["job_name"]: j for j in config["scrape_configs"]}
    assert jobs
    for job in jobs.values():
        assert job.get("metrics_path", "/metrics") == "/metrics"
        assert job.get("authorization", {}).get("credentials_file"), "grasplab's /metrics needs an admin token"
    (configmap,) = [c for c in by_kind("ConfigMap").values() if "prometheus.yml" in c.get("data", {})]
    assert configmap["data"]["prometheus.yml"] == (DEPLOY / "prometheus" / "prometheus.yml").read_text()
    prometheus = by_kind("Deployment")["grasplab-prometheus"]
    mounts = {m["mountPath"] for m in container(prometheus)["volumeMounts"]}
    token = next(iter(jobs.values()))["authorization"]["credentials_file"]
    assert str(pathlib.Path(token).parent) in mounts


def test_the_token_secret_is_read_by_grasplab_and_lets_prometheus_scrape(tmp_path):
    secret = by_kind("Secret")["grasplab-tokens"]["stringData"]
    tokens = tmp_path / "tokens.toml"
    tokens.write_text(secret["tokens.toml"])
    served = Served(["--role", "inference", "--tokens", str(tokens)], cwd=tmp_path)
    try:
        def metrics(token):
            req = urllib.request.Request(served.url + "/metrics", headers={"Authorization": f"Bearer {token}"})
            try:
                with urllib.request.urlopen(req) as r:
                    return r.status, r.read().decode()
            except urllib.error.HTTPError as e:
                return e.code, ""
        status, text = metrics(secret["prometheus-token"])
        assert status == 200 and "grasplab_models_loaded 2" in text
        cell = next(line.split('"')[1] for line in secret["tokens.toml"].splitlines() if "CHANGE-ME-cell" in line)
        assert metrics(cell)[0] == 403
    finally:
        served.stop()
