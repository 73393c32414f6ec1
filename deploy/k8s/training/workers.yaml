# noctua-worker ranks. completions = parallelism = the number of GPUs to train on (the
# job's max_workers); each pod is one rank with one GPU, NCCL all-reduce between pods over
# the pod network, /dev/shm memory-backed for NCCL's intra-node transport. A pod that dies
# is restarted (OnFailure) and rejoins: the coordinator starts a new round from the last
# committed checkpoint. Ranks exit 0 when the training job succeeds, and the Job completes.
apiVersion: batch/v1
kind: Job
metadata:
  name: noctua-workers
  labels:
    app.kubernetes.io/name: noctua
    app.kubernetes.io/component: worker
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  # Restarts allowed in all (node losses, preemptions) before the Job gives up.
  backoffLimit: 16
  template:
    metadata:
      labels:
        app.kubernetes.io/name: noctua
        app.kubernetes.io/component: worker
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      # SIGTERM: the rank finishes its step and leaves the round (docs/distributed.md).
      terminationGracePeriodSeconds: 120
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: worker
          image: noctua-gpu
          command: [noctua-worker]
          args:
            - --coordinator=noctua-coordinator:50051
            - --token-file=/etc/noctua/token/worker-token
            - --tls-ca=/etc/noctua/tls/ca.crt
            - --tls-client-cert=/etc/noctua/tls/worker.crt
            - --tls-client-key=/etc/noctua/tls/worker.key
            - --job=$(NOCTUA_JOB)
            - --name=$(POD_NAME)
            - --host=$(POD_IP)
            - --device=cuda
            - --workdir=/scratch
            - --threads=8
          env:
            - name: NOCTUA_JOB
              valueFrom:
                configMapKeyRef:
                  name: noctua-training
                  key: job
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            - name: POD_IP
              valueFrom:
                fieldRef:
                  fieldPath: status.podIP
          resources:
            requests:
              cpu: "8"
              memory: 48Gi
              nvidia.com/gpu: 1
            limits:
              cpu: "8"
              memory: 64Gi
              nvidia.com/gpu: 1
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: [ALL]
          volumeMounts:
            - name: shared
              mountPath: /shared
            - name: token
              mountPath: /etc/noctua/token
              readOnly: true
            - name: tls
              mountPath: /etc/noctua/tls
              readOnly: true
            - name: dshm
              mountPath: /dev/shm
            - name: scratch
              mountPath: /scratch
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: shared
          persistentVolumeClaim:
            claimName: noctua-shared
        - name: token
          secret:
            secretName: noctua-token
            defaultMode: 0440
            items:
              - {key: worker-token, path: worker-token}
        - name: tls
          secret:
            secretName: noctua-tls
            defaultMode: 0440
            items:
              - {key: ca.crt, path: ca.crt}
              - {key: worker.crt, path: worker.crt}
              - {key: worker.key, path: worker.key}
        - name: dshm
          emptyDir:
            medium: Memory
            sizeLimit: 16Gi
        - name: scratch
          emptyDir:
            sizeLimit: 20Gi
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
