#!/usr/bin/env python3
"""Structural checks of the Kubernetes manifests, for where no schema validator
(kubeconform) is to be had: every document has apiVersion, kind and a name; Deployments
and StatefulSets select their own pods; every Service selects some pod and targets a
port it declares; a StatefulSet's serviceName is a headless Service here; every Secret
volume is the one deploy/README.md says to create; every RAYFARM_* variable is a
setting the daemons read (their key tables in worker/src/cli.rs and
master/src/config.rs, plus the security issue's RAYFARM_KEY_FILE)."""

import pathlib
import re
import sys

import yaml

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parent.parent
API = {"Service": "v1", "StatefulSet": "apps/v1", "Deployment": "apps/v1",
       "Kustomization": "kustomize.config.k8s.io/v1beta1"}
SECRETS = {"rayfarm-worker-key"}


def known_variables():
    names = {"RAYFARM_KEY_FILE"}
    for src in ["worker/src/cli.rs", "master/src/config.rs"]:
        text = (REPO / src).read_text()
        names |= {"RAYFARM_" + k.upper() for k in re.findall(r'key\("([a-z_]+)", Kind::', text)}
    return names


def main():
    errors = []
    docs = []
    for path in sorted(HERE.glob("*.yaml")):
        for i, doc in enumerate(yaml.safe_load_all(path.read_text())):
            if doc is None:
                continue
            where = f"{path.name} document {i + 1}"
            for field in ["apiVersion", "kind"]:
                if field not in doc:
                    errors.append(f"{where}: no {field}")
            kind = doc.get("kind")
            if kind in API and doc.get("apiVersion") != API[kind]:
                errors.append(f"{where}: {kind} is {API[kind]}, not {doc.get('apiVersion')}")
            if kind != "Kustomization" and not doc.get("metadata", {}).get("name"):
                errors.append(f"{where}: no metadata.name")
            docs.append((where, doc))

    listed = [d for _, d in docs if d.get("kind") == "Kustomization"]
    for k in listed:
        for r in k.get("resources", []):
            if not (HERE / r).exists():
                errors.append(f"kustomization.yaml: {r} does not exist")

    variables = known_variables()
    pods = []  # (where, labels, containers)
    services = {d["metadata"]["name"]: (w, d) for w, d in docs if d.get("kind") == "Service"}
    for where, d in docs:
        if d.get("kind") not in ("Deployment", "StatefulSet"):
            continue
        spec = d["spec"]
        labels = spec["template"]["metadata"]["labels"]
        selector = spec["selector"]["matchLabels"]
        if any(labels.get(k) != v for k, v in selector.items()):
            errors.append(f"{where}: selector {selector} does not match the pod labels {labels}")
        pod = spec["template"]["spec"]
        containers = pod["containers"]
        pods.append((where, labels, containers))
        if d["kind"] == "StatefulSet":
            svc = services.get(spec.get("serviceName"))
            if svc is None or svc[1]["spec"].get("clusterIP") != "None":
                errors.append(f"{where}: serviceName {spec.get('serviceName')} is no headless Service here")
        volumes = {v["name"]: v for v in pod.get("volumes", [])}
        claims = {c["metadata"]["name"] for c in spec.get("volumeClaimTemplates", [])}
        for c in containers:
            for m in c.get("volumeMounts", []):
                if m["name"] not in volumes and m["name"] not in claims:
                    errors.append(f"{where}: mount {m['name']} has no volume")
            for e in c.get("env", []):
                if e["name"].startswith("RAYFARM_") and e["name"] not in variables:
                    errors.append(f"{where}: {e['name']} is no setting the daemons read")
        for v in volumes.values():
            if "secret" in v and v["secret"]["secretName"] not in SECRETS:
                errors.append(f"{where}: Secret {v['secret']['secretName']} is not documented")

    for name, (where, svc) in services.items():
        sel = svc["spec"].get("selector", {})
        matches = [p for p in pods if all(p[1].get(k) == v for k, v in sel.items())]
        if not matches:
            errors.append(f"{where}: Service {name} selects no pod")
        for port in svc["spec"]["ports"]:
            target = port.get("targetPort", port["port"])
            for pw, _, containers in matches:
                declared = [p for c in containers for p in c.get("ports", [])]
                if not any(target in (p.get("name"), p.get("containerPort")) for p in declared):
                    errors.append(f"{where}: Service {name} targets {target}, which {pw} does not declare")

    for e in errors:
        print(f"deploy/kubernetes: {e}", file=sys.stderr)
    print(f"deploy/kubernetes: {len(docs)} documents, {len(errors)} problems")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
