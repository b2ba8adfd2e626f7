# The annotator and the store: one instance (SQLite in its volume), role all. Its models come
# compiled into the image; mount a folder and add --models DIR to serve retrained ones.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: grasplab-store
  labels:
    app.kubernetes.io/name: grasplab
    app.kubernetes.io/component: store
spec:
  serviceName: grasplab-store
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: grasplab
      app.kubernetes.io/component: store
  template:
    metadata:
      labels:
        app.kubernetes.io/name: grasplab
        app.kubernetes.io/component: store
    spec:
      terminationGracePeriodSeconds: 40
      containers:
        - name: grasplab
          image: grasplab:0.1.0
          args: ["serve", "--role", "all", "--bind", "0.0.0.0:8080", "--data", "/data",
                 "--tokens", "/etc/grasplab/tokens.toml", "--no-demo", "--log-format", "json"]
          ports:
            - name: http
              containerPort: 8080
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
          resources:
            requests: {cpu: "1", memory: 256Mi}
            limits: {memory: 1Gi}
          volumeMounts:
            - name: data
              mountPath: /data
            - name: tokens
              mountPath: /etc/grasplab
              readOnly: true
      volumes:
        - name: tokens
          secret:
            secretName: grasplab-tokens
            items:
              - key: tokens.toml
                path: tokens.toml
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
---
apiVersion: v1
kind: Service
metadata:
  name: grasplab-store
  labels:
    app.kubernetes.io/name: grasplab
    app.kubernetes.io/component: store
spec:
  selector:
    app.kubernetes.io/name: grasplab
    app.kubernetes.io/component: store
  ports:
    - name: http
      port: 80
      targetPort: 8080
