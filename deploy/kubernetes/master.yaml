# The rayfarm master: one replica with a persistent volume for its images and keys
# (it writes worker.key and client.key there on first start), behind a Service that
# workers and clients inside the cluster reach as rayfarm-master:7878.
---
apiVersion: v1
kind: Service
metadata:
  name: rayfarm-master
  labels:
    app.kubernetes.io/name: rayfarm
    app.kubernetes.io/component: master
spec:
  selector:
    app.kubernetes.io/name: rayfarm
    app.kubernetes.io/component: master
  ports:
    - name: rayfarm
      port: 7878
      targetPort: rayfarm
---
# The StatefulSet's governing Service: a stable name for rayfarm-master-0.
apiVersion: v1
kind: Service
metadata:
  name: rayfarm-master-headless
  labels:
    app.kubernetes.io/name: rayfarm
    app.kubernetes.io/component: master
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: rayfarm
    app.kubernetes.io/component: master
  ports:
    - name: rayfarm
      port: 7878
      targetPort: rayfarm
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: rayfarm-master
  labels:
    app.kubernetes.io/name: rayfarm
    app.kubernetes.io/component: master
spec:
  serviceName: rayfarm-master-headless
  replicas: 1  # one master per farm: it holds the queue and the leases
  selector:
    matchLabels:
      app.kubernetes.io/name: rayfarm
      app.kubernetes.io/component: master
  template:
    metadata:
      labels:
        app.kubernetes.io/name: rayfarm
        app.kubernetes.io/component: master
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: master
          image: rayfarm:latest  # built from deploy/kubernetes/Containerfile
          command: ["/usr/local/bin/rayfarm-master"]
          env:
            - name: RAYFARM_LISTEN
              value: "0.0.0.0:7878"
            - name: RAYFARM_DATA_DIR
              value: /var/lib/rayfarm
          ports:
            - name: rayfarm
              containerPort: 7878
          readinessProbe:
            tcpSocket:
              port: rayfarm
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: rayfarm
            periodSeconds: 20
          resources:
            requests:
              cpu: "1"
              memory: 2Gi
            limits:
              memory: 8Gi  # whole films of the running jobs live in memory
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/rayfarm
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 20Gi
