# rayfarm workers: as many as the cluster lends, each given the worker key by a Secret
# (create it from the master's worker.key, see deploy/README.md). A worker holds no
# state but its asset cache, so it is a Deployment: scale it with
#   kubectl scale deployment/rayfarm-worker --replicas=N
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: rayfarm-worker
  labels:
    app.kubernetes.io/name: rayfarm
    app.kubernetes.io/component: worker
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: rayfarm
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: rayfarm
        app.kubernetes.io/component: worker
    spec:
      # SIGTERM drains: queued buckets go back at once, running ones finish.
      terminationGracePeriodSeconds: 120
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: worker
          image: rayfarm:latest  # built from deploy/kubernetes/Containerfile
          command: ["/usr/local/bin/rayfarm-worker"]
          env:
            - name: RAYFARM_MASTER
              value: rayfarm-master:7878
            - name: RAYFARM_KEY_FILE
              value: /etc/rayfarm/key/worker.key
            - name: RAYFARM_CACHE_DIR
              value: /var/cache/rayfarm
            - name: RAYFARM_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            # One render thread per CPU the pod may use.
            - name: RAYFARM_THREADS
              valueFrom:
                resourceFieldRef:
                  resource: limits.cpu
                  divisor: "1"
          resources:
            requests:
              cpu: "4"
              memory: 4Gi
            limits:
              cpu: "4"
              memory: 8Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: key
              mountPath: /etc/rayfarm/key
              readOnly: true
            - name: cache
              mountPath: /var/cache/rayfarm
      volumes:
        - name: key
          secret:
            secretName: rayfarm-worker-key
            defaultMode: 0400
        - name: cache
          emptyDir:
            sizeLimit: 10Gi
