# Headless Service: DNS returns every ready pod, so gRPC clients can balance client-side with
# round_robin (target "dns:///equidiff.default.svc.cluster.local:50051"). A normal ClusterIP
# Service would pin each long-lived HTTP/2 connection to one pod.
apiVersion: v1
kind: Service
metadata:
  name: equidiff
spec:
  clusterIP: None
  selector: {app: equidiff}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
    - {name: metrics, port: 9090, targetPort: metrics}
    - {name: http, port: 8080, targetPort: http}
