#!/usr/bin/env python3
"""Checks that the deployment files agree with each other and with the server: ports, probes, GPU, affinity.

usage: check_deploy.py REPO_ROOT [--kustomized FILE] [--self-test]

Reads deploy/k8s/*.yaml (or the output of `kubectl kustomize`), docker/compose.yaml, docker/Dockerfile,
docker/entrypoint.sh, and from the sources the server's routes (server/routes.cpp) and serve options
(app/serve_command.cpp). --self-test breaks one thing at a time in a copy of the files and expects each break to
be reported, so that a check which can never fail does not pass unnoticed.
"""
import copy
import pathlib
import re
import shutil
import sys
import tempfile

import yaml

HEALTH_PATH = "/api/v1/health"
METRICS_PATH = "/api/v1/metrics"
AFFINITY_PREFIX = "nginx.ingress.kubernetes.io/"
# A lens session stays open for minutes to hours: nginx must not close a quiet WebSocket sooner than this.
MIN_WEBSOCKET_TIMEOUT_S = 600


class Checker:
    def __init__(self):
        self.failures = []

    def expect(self, condition, message):
        if not condition:
            self.failures.append(message)
        return bool(condition)


def load_k8s(repo, kustomized=None):
    if kustomized is not None:
        return [d for d in yaml.safe_load_all(pathlib.Path(kustomized).read_text()) if d]
    docs = []
    for path in sorted((repo / "deploy/k8s").glob("*.yaml")):
        if path.name == "kustomization.yaml":
            continue
        docs.extend(d for d in yaml.safe_load_all(path.read_text()) if d)
    return docs


def entrypoint_variables(repo):
    """UNVEIL_* variable -> serve flag, from the entry point's table."""
    text = (repo / "docker/entrypoint.sh").read_text()
    return {"UNVEIL_" + name: flag for name, flag in re.findall(r"\b([A-Z][A-Z_]*):(--[a-z-]+)", text)}


def serve_options(repo):
    """The options `unveil serve` accepts, from the CliArgs table in app/serve_command.cpp."""
    text = (repo / "app/serve_command.cpp").read_text()
    table = text[text.index("const CliArgs args("):]
    table = table[:table.index(";")]
    return set(re.findall(r'\{"(--[a-z-]+)", \d+\}', table))


# Serve options that need no variable of their own.
ALIASES = {"--gpu"}  # the same as --gpus N


def check_entrypoint(repo, checker):
    flags = set(entrypoint_variables(repo).values())
    options = serve_options(repo)
    checker.expect(len(options) > 5, "no option table found in app/serve_command.cpp")
    for flag in sorted(flags - options):
        checker.expect(False, f"docker/entrypoint.sh maps a variable to {flag}, which `unveil serve` does not accept")
    for option in sorted(options - flags - ALIASES):
        checker.expect(False, f"`unveil serve {option}` has no UNVEIL_* variable in docker/entrypoint.sh")


def dockerfile_facts(repo):
    text = (repo / "docker/Dockerfile").read_text()
    joined = re.sub(r"\\\n", " ", text)
    runtime = joined.split("AS runtime", 1)[-1]
    expose = re.findall(r"^EXPOSE\s+(\d+)", runtime, re.M)
    user = re.findall(r"^USER\s+(\S+)", runtime, re.M)
    health = re.findall(r"^HEALTHCHECK\s+(.*)$", runtime, re.M)
    env_port = re.findall(r"UNVEIL_PORT=(\d+)", runtime)
    return {"expose": expose, "user": user, "health": health, "env_port": env_port}


def server_routes(repo):
    text = (repo / "server/routes.cpp").read_text()
    return set(re.findall(r'"(/api/v1/[a-z./{}]*)"', text))


def one(docs, kind, checker):
    found = [d for d in docs if d.get("kind") == kind]
    checker.expect(len(found) == 1, f"expected one {kind}, found {len(found)}")
    return found[0] if found else {}


def subset(small, large):
    return bool(small) and all(large.get(k) == v for k, v in small.items())


def container_port(container, ref):
    """The container port that a probe's or Service's port (name or number) names, or None."""
    for port in container.get("ports", []):
        if ref == port.get("name") or ref == port.get("containerPort"):
            return port.get("containerPort")
    return None


def check_k8s(docs, repo, checker):
    deployment = one(docs, "Deployment", checker)
    service = one(docs, "Service", checker)
    ingress = one(docs, "Ingress", checker)
    pdb = one(docs, "PodDisruptionBudget", checker)
    configmap = one(docs, "ConfigMap", checker)
    settings = configmap.get("data", {})
    variables = entrypoint_variables(repo)
    routes = server_routes(repo)
    checker.expect(HEALTH_PATH in routes and METRICS_PATH in routes,
                   f"server/routes.cpp no longer routes {HEALTH_PATH} and {METRICS_PATH}")

    namespaces = {d["metadata"].get("namespace") for d in docs if d.get("kind") != "Namespace"}
    checker.expect(len(namespaces) == 1 and None not in namespaces, f"objects in several namespaces: {namespaces}")

    for key in settings:
        checker.expect(key in variables, f"ConfigMap key {key} is not a setting docker/entrypoint.sh maps to a flag")

    spec = deployment.get("spec", {})
    template = spec.get("template", {})
    pod_labels = template.get("metadata", {}).get("labels", {})
    pod = template.get("spec", {})
    selector = spec.get("selector", {}).get("matchLabels", {})
    checker.expect(subset(selector, pod_labels), "the Deployment's selector does not match its pod labels")
    containers = pod.get("containers", [])
    checker.expect(len(containers) == 1, "expected one container in the pod")
    container = containers[0] if containers else {}

    resources = container.get("resources", {})
    limits, requests = resources.get("limits", {}), resources.get("requests", {})
    checker.expect(str(limits.get("nvidia.com/gpu")) == "1", "the container's limits do not ask for nvidia.com/gpu: 1")
    checker.expect("memory" in limits and "cpu" in limits, "the container has no cpu and memory limits")
    checker.expect("memory" in requests and "cpu" in requests, "the container has no cpu and memory requests")

    port = int(settings.get("UNVEIL_PORT", "0"))
    checker.expect(container_port(container, port) == port,
                   f"no container port is the server's UNVEIL_PORT {port}")
    for probe_name in ("readinessProbe", "livenessProbe", "startupProbe"):
        probe = container.get(probe_name)
        if probe is None and probe_name == "startupProbe":
            continue
        get = (probe or {}).get("httpGet", {})
        checker.expect(get.get("path") == HEALTH_PATH, f"{probe_name} does not GET {HEALTH_PATH}")
        checker.expect(container_port(container, get.get("port")) == port,
                       f"{probe_name} does not point at the server's port")

    annotations = template.get("metadata", {}).get("annotations", {})
    checker.expect(annotations.get("prometheus.io/scrape") == "true", "the pods are not marked for scraping")
    checker.expect(annotations.get("prometheus.io/path") == METRICS_PATH,
                   f"the scrape path is not the server's {METRICS_PATH}")
    checker.expect(str(annotations.get("prometheus.io/port")) == str(port), "the scrape port is not the server's")

    pod_security = pod.get("securityContext", {})
    container_security = container.get("securityContext", {})
    checker.expect(pod_security.get("runAsNonRoot") is True, "the pod does not require a non-root user")
    checker.expect(pod_security.get("runAsUser", 0) != 0, "the pod runs as uid 0")
    checker.expect(container_security.get("allowPrivilegeEscalation") is False, "privilege escalation is allowed")
    mounts = {m.get("mountPath"): m for m in container.get("volumeMounts", [])}
    if container_security.get("readOnlyRootFilesystem"):
        checker.expect("/tmp" in mounts, "a read-only root needs a writable /tmp for uploads")
    data_dir = settings.get("UNVEIL_DATA_DIR")
    checker.expect(data_dir in mounts and mounts[data_dir].get("readOnly") is True,
                   f"the data directory {data_dir} is not mounted read-only")
    env_from = [e.get("configMapRef", {}).get("name") for e in container.get("envFrom", [])]
    checker.expect(configmap.get("metadata", {}).get("name") in env_from, "the container does not read the ConfigMap")

    service_spec = service.get("spec", {})
    checker.expect(subset(service_spec.get("selector", {}), pod_labels), "the Service does not select the pods")
    service_ports = service_spec.get("ports", [])
    checker.expect(len(service_ports) >= 1, "the Service has no port")
    for service_port in service_ports:
        checker.expect(container_port(container, service_port.get("targetPort")) == port,
                       f"the Service's targetPort {service_port.get('targetPort')} is not the container's port")

    pdb_selector = pdb.get("spec", {}).get("selector", {}).get("matchLabels", {})
    checker.expect(subset(pdb_selector, pod_labels), "the PodDisruptionBudget does not select the Deployment's pods")
    budget = pdb.get("spec", {})
    checker.expect("minAvailable" in budget or "maxUnavailable" in budget, "the PodDisruptionBudget sets no budget")

    ingress_annotations = ingress.get("metadata", {}).get("annotations", {})
    checker.expect(ingress_annotations.get(AFFINITY_PREFIX + "affinity") == "cookie",
                   "the Ingress has no cookie affinity: a WebSocket session could land on another pod")
    for timeout in ("proxy-read-timeout", "proxy-send-timeout"):
        value = ingress_annotations.get(AFFINITY_PREFIX + timeout, "0")
        checker.expect(str(value).isdigit() and int(value) >= MIN_WEBSOCKET_TIMEOUT_S,
                       f"the Ingress's {timeout} is under {MIN_WEBSOCKET_TIMEOUT_S} s")
    body = str(ingress_annotations.get(AFFINITY_PREFIX + "proxy-body-size", "1m"))
    upload_mb = int(settings.get("UNVEIL_MAX_UPLOAD_MB", "512"))
    checker.expect(body.endswith("m") and body[:-1].isdigit() and int(body[:-1]) >= upload_mb,
                   f"the Ingress's proxy-body-size {body} is below UNVEIL_MAX_UPLOAD_MB {upload_mb}")
    checker.expect(bool(ingress.get("spec", {}).get("tls")), "the Ingress terminates no TLS")
    service_name = service.get("metadata", {}).get("name")
    port_refs = {p.get("name") for p in service_ports} | {p.get("port") for p in service_ports}
    backends = [path.get("backend", {}).get("service", {})
                for rule in ingress.get("spec", {}).get("rules", [])
                for path in rule.get("http", {}).get("paths", [])]
    checker.expect(len(backends) >= 1, "the Ingress routes nothing")
    for backend in backends:
        ref = backend.get("port", {})
        checker.expect(backend.get("name") == service_name and (ref.get("name") in port_refs or
                                                                ref.get("number") in port_refs),
                       "an Ingress path does not lead to the Service's port")


def check_kustomization(repo, checker):
    kustomization = yaml.safe_load((repo / "deploy/k8s/kustomization.yaml").read_text())
    listed = set(kustomization.get("resources", []))
    present = {p.name for p in (repo / "deploy/k8s").glob("*.yaml")} - {"kustomization.yaml"}
    checker.expect(listed == present, f"kustomization.yaml lists {sorted(listed)} but the folder has {sorted(present)}")


def check_compose(compose, repo, checker):
    services = compose.get("services", {})
    checker.expect(len(services) == 1, "expected one service in docker/compose.yaml")
    service = next(iter(services.values()), {})
    variables = entrypoint_variables(repo)
    environment = service.get("environment", {})
    for key in environment:
        if key.startswith("UNVEIL_"):
            checker.expect(key in variables, f"compose sets {key}, which docker/entrypoint.sh does not map to a flag")
    devices = service.get("deploy", {}).get("resources", {}).get("reservations", {}).get("devices", [])
    checker.expect(any(d.get("driver") == "nvidia" and "gpu" in d.get("capabilities", []) and
                       (d.get("count") == "all" or isinstance(d.get("count"), int)) for d in devices),
                   "compose reserves no NVIDIA GPU")
    data_dir = environment.get("UNVEIL_DATA_DIR")
    volumes = service.get("volumes", [])
    checker.expect(any(isinstance(v, dict) and v.get("target") == data_dir and v.get("read_only") is True
                       for v in volumes), f"compose does not mount {data_dir} read-only")
    checker.expect(service.get("restart") in ("always", "unless-stopped", "on-failure"), "compose sets no restart")
    test = service.get("healthcheck", {}).get("test", [])
    checker.expect("health" in test, "the compose healthcheck does not run `unveil health`")
    port = str(environment.get("UNVEIL_PORT"))
    checker.expect(any(str(p).endswith(":" + port) for p in service.get("ports", [])),
                   f"compose publishes no port mapped to the server's {port}")
    if service.get("read_only"):
        checker.expect(any(isinstance(v, dict) and v.get("target") == "/tmp" for v in volumes),
                       "a read-only container needs a writable /tmp for uploads")


def check_dockerfile(facts, k8s_docs, checker):
    deployment = next((d for d in k8s_docs if d.get("kind") == "Deployment"), {})
    pod = deployment.get("spec", {}).get("template", {}).get("spec", {})
    checker.expect(facts["expose"] == facts["env_port"] and len(facts["expose"]) == 1,
                   "the runtime stage's EXPOSE is not its UNVEIL_PORT")
    checker.expect(len(facts["health"]) == 1 and "health" in facts["health"][0],
                   "the runtime stage has no HEALTHCHECK running `unveil health`")
    user = facts["user"][0] if facts["user"] else "0"
    uid = user.split(":")[0]
    checker.expect(uid.isdigit() and uid != "0", "the runtime stage's USER is not a numeric non-root uid")
    checker.expect(str(pod.get("securityContext", {}).get("runAsUser")) == uid,
                   "the pod's runAsUser is not the image's USER")


def check_all(repo, k8s_docs, compose, facts):
    checker = Checker()
    check_k8s(k8s_docs, repo, checker)
    check_compose(compose, repo, checker)
    check_dockerfile(facts, k8s_docs, checker)
    return checker.failures


def find(docs, kind):
    return next(d for d in docs if d.get("kind") == kind)


def container(docs):
    return find(docs, "Deployment")["spec"]["template"]["spec"]["containers"][0]


def annotations(docs):
    return find(docs, "Ingress")["metadata"]["annotations"]


# Each break must be reported; (what, function that breaks a copy in place).
BREAKS = [
    ("no GPU limit", lambda k, c: container(k)["resources"]["limits"].pop("nvidia.com/gpu")),
    ("liveness probe on another path", lambda k, c: container(k)["livenessProbe"]["httpGet"].update(path="/")),
    ("readiness probe on another port", lambda k, c: container(k)["readinessProbe"]["httpGet"].update(port=9999)),
    ("no Ingress affinity", lambda k, c: annotations(k).pop("nginx.ingress.kubernetes.io/affinity")),
    ("short WebSocket timeout",
     lambda k, c: annotations(k).update({"nginx.ingress.kubernetes.io/proxy-read-timeout": "60"})),
    ("PDB selecting other pods",
     lambda k, c: find(k, "PodDisruptionBudget")["spec"]["selector"]["matchLabels"].update(
         {"app.kubernetes.io/component": "other"})),
    ("Service targetPort elsewhere", lambda k, c: find(k, "Service")["spec"]["ports"][0].update(targetPort=8081)),
    ("scrape path elsewhere",
     lambda k, c: find(k, "Deployment")["spec"]["template"]["metadata"]["annotations"].update(
         {"prometheus.io/path": "/metrics"})),
    ("ConfigMap key without a flag", lambda k, c: find(k, "ConfigMap")["data"].update(UNVEIL_NO_SUCH_SETTING="1")),
    ("data writable", lambda k, c: [m.update(readOnly=False) for m in container(k)["volumeMounts"]]),
    ("root user", lambda k, c: find(k, "Deployment")["spec"]["template"]["spec"]["securityContext"].update(
        runAsNonRoot=False)),
    ("compose without a GPU", lambda k, c: c["services"]["unveil"].pop("deploy")),
    ("compose data writable",
     lambda k, c: [v.update(read_only=False) for v in c["services"]["unveil"]["volumes"] if isinstance(v, dict)]),
    ("compose without a healthcheck", lambda k, c: c["services"]["unveil"].pop("healthcheck")),
]


def self_test(repo, k8s_docs, compose, facts):
    base = check_all(repo, k8s_docs, compose, facts)
    if base:
        print("the files themselves fail, so breaks cannot be told apart:\n  " + "\n  ".join(base))
        return 1
    missed = []
    for what, apply_break in BREAKS:
        k, c = copy.deepcopy(k8s_docs), copy.deepcopy(compose)
        apply_break(k, c)
        failures = check_all(repo, k, c, facts)
        print(f"{what}: {'; '.join(failures) if failures else 'NOT REPORTED'}")
        if not failures:
            missed.append(what)
    # The entry point's table against serve's options: rename one flag in a copy of the two files.
    with tempfile.TemporaryDirectory() as scratch:
        copy_root = pathlib.Path(scratch)
        for name in ("docker/entrypoint.sh", "app/serve_command.cpp"):
            (copy_root / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(repo / name, copy_root / name)
        entry = copy_root / "docker/entrypoint.sh"
        entry.write_text(entry.read_text().replace(":--max-sessions ", ":--max-session "))
        checker = Checker()
        check_entrypoint(copy_root, checker)
        print(f"entry point flag renamed: {'; '.join(checker.failures) or 'NOT REPORTED'}")
        if len(checker.failures) != 2:
            missed.append("entry point flag renamed")
    if missed:
        print("breaks that passed unreported: " + ", ".join(missed))
        return 1
    print(f"{len(BREAKS) + 1} breaks, each reported")
    return 0


def main(argv):
    if len(argv) < 2:
        print(__doc__)
        return 2
    repo = pathlib.Path(argv[1]).resolve()
    kustomized = argv[argv.index("--kustomized") + 1] if "--kustomized" in argv else None
    k8s_docs = load_k8s(repo, kustomized)
    compose = yaml.safe_load((repo / "docker/compose.yaml").read_text())
    facts = dockerfile_facts(repo)
    if "--self-test" in argv:
        return self_test(repo, k8s_docs, compose, facts)
    failures = check_all(repo, k8s_docs, compose, facts)
    checker = Checker()
    check_kustomization(repo, checker)
    check_entrypoint(repo, checker)
    failures += checker.failures
    for failure in failures:
        print("FAIL: " + failure)
    print(f"checked {len(k8s_docs)} Kubernetes objects, docker/compose.yaml and docker/Dockerfile: "
          f"{len(failures)} problem(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
