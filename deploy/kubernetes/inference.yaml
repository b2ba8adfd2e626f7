# Stateless inference replicas (role inference: no store, no data folder), ready once their
# compiled-in models are loaded, behind one Service; robot cells call /multigrasp, /classify or
# the Open Inference Protocol (/v2) on it. Scale with `kubectl scale` or the autoscaler below.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: grasplab-inference
  labels:
    app.kubernetes.io/name: grasplab
    app.kubernetes.io/component: inference
spec:
  replicas: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: grasplab
      app.kubernetes.io/component: inference
  template:
    metadata:
      labels:
        app.kubernetes.io/name: grasplab
        app.kubernetes.io/component: inference
    spec:
      terminationGracePeriodSeconds: 40
      containers:
        - name: grasplab
          image: grasplab:0.1.0
          args: ["serve", "--role", "inference", "--bind", "0.0.0.0:8080",
                 "--tokens", "/etc/grasplab/tokens.toml", "--workers", "2", "--queue", "16", "--log-format", "json"]
          env:
            - name: RAYON_NUM_THREADS
              value: "2"
          ports:
            - name: http
              containerPort: 8080
          readinessProbe:
            httpGet: {path: /v2/health/ready, port: http}
            periodSeconds: 2
          livenessProbe:
            httpGet: {path: /v2/health/live, port: http}
            periodSeconds: 10
          resources:
            requests: {cpu: "2", memory: 256Mi}
            limits: {memory: 512Mi}
          volumeMounts:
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
---
apiVersion: v1
kind: Service
metadata:
  name: grasplab-inference
  labels:
    app.kubernetes.io/name: grasplab
    app.kubernetes.io/component: inference
spec:
  selector:
    app.kubernetes.io/name: grasplab
    app.kubernetes.io/component: inference
  ports:
    - name: http
      port: 80
      targetPort: 8080
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: grasplab-inference
  labels:
    app.kubernetes.io/name: grasplab
    app.kubernetes.io/component: inference
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: grasplab-inference
  minReplicas: 2
  maxReplicas: 12
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
