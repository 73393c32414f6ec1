# noctua-coordinator: one replica (its journal has one writer), Recreate so an old pod has
# released the state volume before the new one starts. Workers and `noctua job` reach it at
# noctua-coordinator:50051 over mutual TLS (a client certificate of the cluster's CA, from
# make-certs.sh), and every RPC carries its role's token from the noctua-token Secret
# (`noctua job`: key token; workers: key worker-token). The kubelet's probes, which cannot
# present a certificate, ask the plaintext health-only port 8081.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: noctua-coordinator
  labels:
    app.kubernetes.io/name: noctua
    app.kubernetes.io/component: coordinator
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: noctua
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: noctua
        app.kubernetes.io/component: coordinator
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      # SIGTERM: in-flight calls get --shutdown-grace (10 s) before the journal is closed.
      terminationGracePeriodSeconds: 30
      containers:
        - name: coordinator
          image: noctua-cpu
          command: [noctua-coordinator]
          args:
            - --listen=0.0.0.0:50051
            - --state-dir=/var/lib/noctua/state
            - --token-file=/etc/noctua/token/token
            - --worker-token-file=/etc/noctua/token/worker-token
            - --verify-checkpoints=crc32
            - --data-root=/shared/data
            - --checkpoint-root=/shared/checkpoints
            - --tls-cert=/etc/noctua/tls/coordinator.crt
            - --tls-key=/etc/noctua/tls/coordinator.key
            - --tls-client-ca=/etc/noctua/tls/ca.crt
            - --health-listen=0.0.0.0:8081
          ports:
            - name: grpc
              containerPort: 50051
            - name: health
              containerPort: 8081
          readinessProbe:
            grpc:
              port: 8081
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 8081
            initialDelaySeconds: 10
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: [ALL]
          volumeMounts:
            - name: state
              mountPath: /var/lib/noctua/state
            - name: shared
              mountPath: /shared
            - name: token
              mountPath: /etc/noctua/token
              readOnly: true
            - name: tls
              mountPath: /etc/noctua/tls
              readOnly: true
      volumes:
        - name: state
          persistentVolumeClaim:
            claimName: noctua-state
        # The coordinator checks committed checkpoints (size) on the shared volume.
        - name: shared
          persistentVolumeClaim:
            claimName: noctua-shared
        - name: token
          secret:
            secretName: noctua-token
            defaultMode: 0440
            items:
              - {key: token, path: token}
              - {key: worker-token, path: worker-token}
        - name: tls
          secret:
            secretName: noctua-tls
            defaultMode: 0440
            items:
              - {key: ca.crt, path: ca.crt}
              - {key: coordinator.crt, path: coordinator.crt}
              - {key: coordinator.key, path: coordinator.key}
---
apiVersion: v1
kind: Service
metadata:
  name: noctua-coordinator
  labels:
    app.kubernetes.io/name: noctua
    app.kubernetes.io/component: coordinator
spec:
  selector:
    app.kubernetes.io/name: noctua
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
