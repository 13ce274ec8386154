# EquiDiff inference server on Kubernetes: a Deployment whose pods are ready only when the
# gRPC health service says SERVING (weights loaded, not draining).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: equidiff
  labels: {app: equidiff}
spec:
  replicas: 2
  selector:
    matchLabels: {app: equidiff}
  template:
    metadata:
      labels: {app: equidiff}
    spec:
      terminationGracePeriodSeconds: 30   # > --drain_seconds: SIGTERM drains, then exits 0
      containers:
        - name: server
          image: equidiff-serve:latest
          # Threads come from the CPU limit below (the cgroup quota), printed at start.
          args: ["--drain_seconds", "20"]
          ports:
            - {name: grpc, containerPort: 50051}
            - {name: metrics, containerPort: 9090}
          readinessProbe:
            grpc: {port: 50051}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50051}
            initialDelaySeconds: 10
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests: {cpu: "2", memory: "512Mi"}
            limits: {cpu: "2", memory: "1Gi"}
