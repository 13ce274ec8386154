# Scaling: more load -> more replicas (each replica's compute threads are its CPUs), and
# voluntary disruptions (node drains, cluster upgrades) never take the last ready replica.
# Scaling on the queue instead of CPU: docs/containers.md#autoscaling.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: equidiff
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: equidiff}
  minReplicas: 2
  maxReplicas: 10
  metrics:
    # A busy replica runs its diffusion steps on every CPU of its limit: scale out before all are saturated.
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300   # load comes in bursts; do not stop pods between them
      policies: [{type: Pods, value: 1, periodSeconds: 60}]
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: equidiff
spec:
  maxUnavailable: 1
  selector:
    matchLabels: {app: equidiff}
