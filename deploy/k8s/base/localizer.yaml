# noctua-localizer: the LocalizePair service. Stateless apart from its keyframe cache, so it
# scales by replicas; NOT_SERVING (not ready) until its model is loaded. Robots reach it over
# mutual TLS (the client certificate of make-certs.sh) with the localize token; the probes ask
# the plaintext health-only port 8081, which mirrors the main port's health. It serves the
# checkpoint copied to /shared/models/joint.nck (docs/deploy.md); SIGHUP or ReloadModel (the
# operators' admin token; the robots' is refused) swap in a new one without a restart.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: noctua-localizer
  labels:
    app.kubernetes.io/name: noctua
    app.kubernetes.io/component: localizer
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: noctua
      app.kubernetes.io/component: localizer
  template:
    metadata:
      labels:
        app.kubernetes.io/name: noctua
        app.kubernetes.io/component: localizer
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      terminationGracePeriodSeconds: 30
      containers:
        - name: localizer
          image: noctua-cpu
          command: [noctua-localizer]
          args:
            - --config=/etc/noctua/config/config.json
            - --method=joint
            - --checkpoint=/shared/models/joint.nck
            - --model-dir=/shared/models
            - --device=cpu
            - --listen=0.0.0.0:50052
            - --workers=4
            - --queue-size=64
            - --token-file=/etc/noctua/token/localize-token
            - --admin-token-file=/etc/noctua/token/admin-token
            - --metrics-port=9102
            - --metrics-address=0.0.0.0
            - --tls-cert=/etc/noctua/tls/localizer.crt
            - --tls-key=/etc/noctua/tls/localizer.key
            - --tls-client-ca=/etc/noctua/tls/ca.crt
            - --health-listen=0.0.0.0:8081
          ports:
            - name: grpc
              containerPort: 50052
            - name: health
              containerPort: 8081
            - name: metrics
              containerPort: 9102
          # Loading the model takes a while on a cold node: the startup probe allows 5 min
          # before liveness takes over; readiness follows the service's own health.
          startupProbe:
            grpc:
              port: 8081
            periodSeconds: 5
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 8081
              service: noctua.v1.Localization
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 8081
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: "4"
              memory: 6Gi
            limits:
              cpu: "4"
              memory: 8Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: [ALL]
          volumeMounts:
            - name: shared
              mountPath: /shared
              readOnly: true
            - name: token
              mountPath: /etc/noctua/token
              readOnly: true
            - name: tls
              mountPath: /etc/noctua/tls
              readOnly: true
            - name: config
              mountPath: /etc/noctua/config
              readOnly: true
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: shared
          persistentVolumeClaim:
            claimName: noctua-shared
            readOnly: true
        - name: token
          secret:
            secretName: noctua-token
            defaultMode: 0440
            items:
              - {key: localize-token, path: localize-token}
              - {key: admin-token, path: admin-token}
        - name: tls
          secret:
            secretName: noctua-tls
            defaultMode: 0440
            items:
              - {key: ca.crt, path: ca.crt}
              - {key: localizer.crt, path: localizer.crt}
              - {key: localizer.key, path: localizer.key}
        - name: config
          configMap:
            name: noctua-config
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
---
apiVersion: v1
kind: Service
metadata:
  name: noctua-localizer
  labels:
    app.kubernetes.io/name: noctua
    app.kubernetes.io/component: localizer
spec:
  selector:
    app.kubernetes.io/name: noctua
    app.kubernetes.io/component: localizer
  ports:
    - name: grpc
      port: 50052
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9102
      targetPort: metrics
