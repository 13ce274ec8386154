# EquiDiff inference server on Kubernetes: a Deployment whose pods are ready only when the
# gRPC health service says SERVING (weights loaded, not in the lame duck, not draining).
# Stopping a pod (rollout, scale-in, node drain): SIGTERM -> the server's lame duck
# (--lame_duck_seconds: health NOT_SERVING, so the readiness probe fails and traffic moves
# away, while calls are still served) -> GOAWAY and drain (--drain_seconds) -> exit 0, all
# within terminationGracePeriodSeconds (docs/serving.md#drain). No preStop hook: the lame duck
# is the server's own (a preStop sleep would add to the grace period it must fit in).
# tests/k8s_manifests_test.py checks that ports, probes, grace period, HPA and PDB agree with
# the server's flags.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: equidiff
  labels: {app: equidiff}
spec:
  replicas: 2
  selector:
    matchLabels: {app: equidiff}
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxSurge: 1, maxUnavailable: 0}   # a new pod is ready before an old one stops
  template:
    metadata:
      labels: {app: equidiff}
    spec:
      # > lame duck 10 s + drain 20 s: SIGTERM leads to exit 0 before the pod is killed.
      terminationGracePeriodSeconds: 40
      containers:
        - name: server
          image: equidiff-serve:latest
          # Threads come from the CPU limit below (the cgroup quota), printed at start.
          # --http_address (the HTTP/JSON API, issue 28) needs a server that has that flag.
          args: ["--address=0.0.0.0:50051", "--metrics_address=0.0.0.0:9090", "--http_address=0.0.0.0:8080",
                 "--lame_duck_seconds=10", "--drain_seconds=20"]
          ports:
            - {name: grpc, containerPort: 50051}
            - {name: metrics, containerPort: 9090}
            - {name: http, containerPort: 8080}
          # Ready = the gRPC health service says SERVING for the EquiDiff service; NOT_SERVING
          # from SIGTERM on, noticed within periodSeconds x failureThreshold (< the lame duck).
          readinessProbe:
            grpc: {port: 50051, service: equidiff.v1.EquiDiff}
            periodSeconds: 2
            failureThreshold: 1
          # Alive = the process answers HTTP; not the health service, which says NOT_SERVING in
          # the lame duck and the drain on purpose.
          livenessProbe:
            httpGet: {path: /metrics, port: metrics}
            initialDelaySeconds: 10
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests: {cpu: "2", memory: "512Mi"}   # the HPA's CPU utilisation is relative to this
            limits: {cpu: "2", memory: "1Gi"}
