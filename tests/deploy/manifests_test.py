#!/usr/bin/env python3
"""deploy/ agrees with itself, the image and the binaries.

Parses every YAML file under deploy/ (compose and Kubernetes), deploy/Dockerfile and
deploy/Dockerfile.cuda, and checks: ports, the /models path and its volume mounts, the
probe service name (the one server/server.cc reports health for), the uid, the PVC
access mode, and that every command line's flags are in the binary's --help.

  manifests_test.py SOURCE_DIR SERVER CLIENT TRAINER
"""
import glob
import json
import os
import re
import shlex
import subprocess
import sys

import yaml

failures = []


def check(condition, message):
    if not condition:
        failures.append(message)
    return condition


def dockerfile(path):
    """Instructions of one Dockerfile as (KEYWORD, argument text), continuations joined."""
    lines, current = [], ""
    for raw in open(path, encoding="utf-8"):
        line = raw.rstrip("\n")
        # Comment lines go, also inside a continuation (as Docker's parser does).
        if line.lstrip().startswith("#") or (not current and not line.strip()):
            continue
        if line.endswith("\\"):
            current += line[:-1] + " "
            continue
        current += line
        keyword, _, rest = current.strip().partition(" ")
        lines.append((keyword.upper(), rest.strip()))
        current = ""
    return lines


def exec_form(text):
    text = text.strip()
    return json.loads(text) if text.startswith("[") else shlex.split(text)


def image_facts(path):
    instructions = dockerfile(path)
    starts = [i for i, (k, _) in enumerate(instructions) if k == "FROM"]
    stages = [instructions[a:b] for a, b in zip(starts, starts[1:] + [len(instructions)])]
    named = {}
    for stage in stages:
        words = stage[0][1].split()
        if len(words) == 3 and words[1].upper() == "AS":
            named[words[2]] = stage
    # The image is the last stage, on top of the stages it is FROM (deploy/Dockerfile's
    # last stage adds the binaries to its `runtime` stage).
    final = stages[-1]
    while final[0][1].split()[0] in named:
        final = named[final[0][1].split()[0]] + final[1:]
    facts = {"expose": set(), "volume": [], "env": {}, "user": None, "cmd": None,
             "health": None, "uid": None, "gid": None, "from": final[0][1]}
    for keyword, rest in final:
        if keyword == "EXPOSE":
            facts["expose"] |= {int(p.split("/")[0]) for p in rest.split()}
        elif keyword == "VOLUME":
            facts["volume"] += exec_form(rest)
        elif keyword == "ENV":
            for item in shlex.split(rest):
                name, _, value = item.partition("=")
                facts["env"][name] = value
        elif keyword == "USER":
            facts["user"] = rest
        elif keyword == "CMD":
            facts["cmd"] = exec_form(rest)
        elif keyword == "HEALTHCHECK":
            facts["health"] = exec_form(rest[rest.index("CMD") + 3:])
        elif keyword == "RUN":
            m = re.search(r"useradd .*--uid (\d+)", rest)
            if m:
                facts["uid"] = int(m.group(1))
            m = re.search(r"groupadd .*--gid (\d+)", rest)
            if m:
                facts["gid"] = int(m.group(1))
        elif keyword == "ENTRYPOINT":
            failures.append(f"{path}: ENTRYPOINT would wrap the commands the manifests give")
    return facts


def help_flags(binary, *args):
    out = subprocess.run([binary, *args], capture_output=True, text=True, timeout=30)
    return set(re.findall(r"--[a-z][a-z0-9-]*", out.stdout + out.stderr))


def flags_of(command):
    return [a.split("=")[0] for a in command if a.startswith("--")]


def flag_value(command, flag):
    for i, a in enumerate(command):
        if a == flag and i + 1 < len(command):
            return command[i + 1]
        if a.startswith(flag + "="):
            return a.split("=", 1)[1]
    return None


def check_security(name, pod, image):
    context = pod.get("securityContext", {})
    check(context.get("runAsUser") == image["uid"], f"{name}: runAsUser is not the image's uid")
    check(context.get("runAsGroup") == image["gid"], f"{name}: runAsGroup is not the image's gid")
    check(context.get("fsGroup") == image["gid"], f"{name}: fsGroup is not the image's gid")


def port_of(address):
    return int(address.rsplit(":", 1)[1])


def main():
    source, server, client, trainer = sys.argv[1:5]
    deploy = os.path.join(source, "deploy")
    binaries = {
        "retarget-server": help_flags(server, "--help"),
        "retarget-client": help_flags(client, "--help"),
        "retarget-train": help_flags(trainer, "--help"),
    }
    check("--metrics-listen" in binaries["retarget-server"], "server --help lists no flags?")

    def check_command(where, command):
        if not check(command and command[0] in binaries, f"{where}: runs {command[:1]}, "
                     f"not one of {sorted(binaries)}"):
            return
        for flag in flags_of(command):
            check(flag in binaries[command[0]],
                  f"{where}: {command[0]} has no flag {flag} (not in its --help)")

    # Health is reported for "" and for this service (server/server.cc).
    proto = open(os.path.join(source, "proto/retarget/v1/retarget.proto")).read()
    package = re.search(r"^package\s+([\w.]+);", proto, re.M).group(1)
    service_name = package + "." + re.search(r"^service\s+(\w+)", proto, re.M).group(1)
    server_cc = open(os.path.join(source, "server/server.cc")).read()
    check(f'SetServingStatus("{service_name}"' in server_cc,
          f"server/server.cc does not report health for {service_name}")

    # --- the images ---
    cpu = image_facts(os.path.join(deploy, "Dockerfile"))
    cuda = image_facts(os.path.join(deploy, "Dockerfile.cuda"))
    check(cpu["from"].startswith("debian:bookworm"), f"Dockerfile runtime stage is {cpu['from']}")
    cmd = cpu["cmd"]
    check_command("Dockerfile CMD", cmd)
    check_command("Dockerfile HEALTHCHECK", cpu["health"])
    grpc_port = port_of(flag_value(cmd, "--listen"))
    metrics_port = port_of(flag_value(cmd, "--metrics-listen"))
    models = flag_value(cmd, "--models")
    check(flag_value(cmd, "--listen").startswith("0.0.0.0:"), "the server must listen on 0.0.0.0")
    check(cpu["expose"] == {grpc_port, metrics_port},
          f"EXPOSE {cpu['expose']} != the CMD's ports {grpc_port}, {metrics_port}")
    check(cpu["volume"] == [models], f"VOLUME {cpu['volume']} != --models {models}")
    check(cpu["health"][-1] == "health" and
          port_of(flag_value(cpu["health"], "--server")) == grpc_port,
          f"HEALTHCHECK {cpu['health']} does not check port {grpc_port}")
    check(cpu["user"] not in (None, "root", "0"), "the runtime stage runs as root")
    check(cpu["uid"] is not None, "no useradd --uid in the runtime stage")
    check(cpu["gid"] is not None, "no groupadd --gid in the runtime stage")
    check(cuda["env"].items() >= cpu["env"].items(),
          f"Dockerfile.cuda ENV {cuda['env']} lacks Dockerfile's {cpu['env']}")
    for key in ("expose", "volume", "user", "uid", "gid", "health"):
        check(cuda[key] == cpu[key],
              f"Dockerfile.cuda {key} {cuda[key]} differs from Dockerfile's {cpu[key]}")
    check(cuda["cmd"] == cmd, f"Dockerfile.cuda CMD {cuda['cmd']} differs from {cmd}")

    # --- every YAML file parses ---
    documents = {}
    for path in sorted(glob.glob(os.path.join(deploy, "**", "*.yaml"), recursive=True)):
        try:
            documents[os.path.relpath(path, deploy)] = [
                d for d in yaml.safe_load_all(open(path, encoding="utf-8")) if d is not None]
        except yaml.YAMLError as e:
            failures.append(f"{path}: {e}")
    check("compose.yaml" in documents, "no deploy/compose.yaml")
    kinds = {}
    for name, docs in documents.items():
        if not name.startswith("k8s/"):
            continue
        for d in docs:
            check(isinstance(d, dict) and "kind" in d and "apiVersion" in d,
                  f"{name}: a document without kind/apiVersion")
            kinds.setdefault(d["kind"], []).append((name, d))

    # --- Kubernetes ---
    claims = {d["metadata"]["name"]: d for _, d in kinds.get("PersistentVolumeClaim", [])}
    models_claim = None
    deployments = kinds.get("Deployment", [])
    check(len(deployments) >= 2, "want the CPU Deployment and its GPU variant")
    saw_gpu = False
    for name, d in deployments:
        pod = d["spec"]["template"]["spec"]
        labels = d["spec"]["template"]["metadata"]["labels"]
        check(d["spec"]["selector"]["matchLabels"].items() <= labels.items(),
              f"{name}: selector does not match the pod labels")
        check_security(name, pod, cpu)
        volumes = {v["name"]: v for v in pod["volumes"]}
        server_containers = [c for c in pod["containers"] if c["command"][0] == "retarget-server"]
        check(len(server_containers) == 1, f"{name}: no retarget-server container")
        for c in server_containers:
            command = c["command"]
            check_command(f"{name} {c['name']}", command)
            ports = {p["name"]: p["containerPort"] for p in c["ports"]}
            check(ports.get("grpc") == port_of(flag_value(command, "--listen")) == grpc_port,
                  f"{name}: grpc port {ports.get('grpc')} != --listen / image {grpc_port}")
            check(ports.get("metrics") == port_of(flag_value(command, "--metrics-listen"))
                  == metrics_port, f"{name}: metrics port != --metrics-listen / image")
            check(flag_value(command, "--models") == models, f"{name}: --models is not {models}")
            mounts = {m["mountPath"]: m["name"] for m in c["volumeMounts"]}
            check(models in mounts, f"{name}: nothing mounted at {models}")
            claim = volumes.get(mounts.get(models), {}).get("persistentVolumeClaim", {})
            models_claim = claim.get("claimName")
            check(models_claim in claims, f"{name}: {models} is not a PVC of pvc.yaml")
            for probe in ("readinessProbe", "livenessProbe", "startupProbe"):
                grpc = c.get(probe, {}).get("grpc")
                if check(grpc is not None, f"{name}: {probe} is not a native gRPC probe"):
                    check(grpc.get("port") == grpc_port, f"{name}: {probe} port != {grpc_port}")
                    check(grpc.get("service") == service_name,
                          f"{name}: {probe} service {grpc.get('service')!r} != {service_name}")
            check("requests" in c.get("resources", {}), f"{name}: no resource requests")
            grace = float(flag_value(command, "--grace-s") or 10)
            check(pod.get("terminationGracePeriodSeconds", 30) > grace,
                  f"{name}: terminationGracePeriodSeconds <= --grace-s {grace}")
            gpu = c["resources"].get("limits", {}).get("nvidia.com/gpu")
            if gpu:
                saw_gpu = True
                check(flag_value(command, "--device", ) and
                      flag_value(command, "--device").startswith("cuda"),
                      f"{name}: a GPU pod without --device cuda")
                check(c["image"].endswith(":cuda"), f"{name}: a GPU pod on the CPU image")
        for c in pod.get("initContainers", []):
            for m in c.get("volumeMounts", []):
                check(volumes.get(m["name"], {}).get("persistentVolumeClaim", {}).get(
                    "claimName") == models_claim, f"{name}: init container mounts another volume")
    check(saw_gpu, "no Deployment asks for nvidia.com/gpu")
    if models_claim in claims:
        check("ReadWriteMany" in claims[models_claim]["spec"]["accessModes"],
              f"PVC {models_claim} is not ReadWriteMany")

    server_labels = deployments[0][1]["spec"]["template"]["metadata"]["labels"] if deployments else {}
    deployment_names = {d["metadata"]["name"] for _, d in deployments}
    for name, s in kinds.get("Service", []):
        check(s["spec"]["selector"].items() <= server_labels.items(),
              f"{name}: Service {s['metadata']['name']} selects no server pod")
        for p in s["spec"]["ports"]:
            check(p.get("targetPort") in ("grpc", "metrics", grpc_port, metrics_port),
                  f"{name}: targetPort {p.get('targetPort')} is no server port")
    check(kinds.get("Service"), "no Service")
    for name, h in kinds.get("HorizontalPodAutoscaler", []):
        check(h["spec"]["scaleTargetRef"]["name"] in deployment_names,
              f"{name}: the HPA scales {h['spec']['scaleTargetRef']['name']}, no Deployment")
    check(kinds.get("HorizontalPodAutoscaler"), "no HorizontalPodAutoscaler")

    jobs = kinds.get("Job", [])
    check(jobs, "no trainer Job")
    configmaps = {d["metadata"]["name"]: d for _, d in kinds.get("ConfigMap", [])}
    for name, j in jobs:
        pod = j["spec"]["template"]["spec"]
        volumes = {v["name"]: v for v in pod["volumes"]}
        check_security(name, pod, cpu)
        for c in pod["containers"]:
            command = c["command"]
            check_command(f"{name} {c['name']}", command)
            out = flag_value(command, "--out")
            mounts = {m["mountPath"]: m["name"] for m in c["volumeMounts"]}
            check(out == models and out in mounts, f"{name}: --out {out} is not the models mount")
            check(volumes.get(mounts.get(out), {}).get("persistentVolumeClaim", {}).get(
                "claimName") == models_claim, f"{name}: writes to another PVC than the servers read")
            config = flag_value(command, "--config")
            for path, volume in mounts.items():
                cm = volumes[volume].get("configMap")
                if cm and config.startswith(path + "/"):
                    text = configmaps[cm["name"]]["data"][os.path.basename(config)]
                    repo = json.load(open(os.path.join(source, "configs/cpu.json")))
                    check(json.loads(text) == repo,
                          f"{name}: the ConfigMap's config differs from configs/cpu.json")

    # --- compose ---
    compose = (documents.get("compose.yaml") or [{}])[0]
    services = compose.get("services", {})
    server_svc = services.get("server", {})
    train_svc = next((s for n, s in services.items() if n != "server"), {})
    check(server_svc and train_svc, "compose.yaml: want a server and a trainer service")
    def volume_at(service, target):
        for v in service.get("volumes", []):
            parts = v.split(":") if isinstance(v, str) else [v["source"], v["target"]]
            if parts[1] == target:
                return parts[0]
        return None
    check(volume_at(server_svc, models) in compose.get("volumes", {}),
          f"compose.yaml: the server has no named volume at {models}")
    check(volume_at(server_svc, models) == volume_at(train_svc, models),
          "compose.yaml: the trainer writes into another volume than the server reads")
    published = [str(p) for p in server_svc.get("ports", [])]
    check(any(p.endswith(f":{grpc_port}") for p in published),
          f"compose.yaml: port {grpc_port} not published")
    check(any(p.endswith(f":{metrics_port}") for p in published),
          f"compose.yaml: port {metrics_port} not published")
    for n, s in services.items():
        if "command" in s:
            command = s["command"] if isinstance(s["command"], list) else shlex.split(s["command"])
            check_command(f"compose.yaml {n}", command)
    train_command = train_svc.get("command", [])
    check(flag_value(train_command, "--out") == models, "compose.yaml: the trainer's --out")

    if failures:
        for f in failures:
            print("FAIL:", f)
        print(f"0 passed, {len(failures)} failed")
        return 1
    print(f"deploy manifests: {len(documents)} YAML files, 2 Dockerfiles agree "
          f"(ports {grpc_port}/{metrics_port}, {models}, probe service {service_name})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
