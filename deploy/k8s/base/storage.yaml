# The coordinator's journal and snapshot (one writer: ReadWriteOnce).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: noctua-state
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests:
      storage: 1Gi
---
# Shared storage every pod mounts at /shared: the dataset (/shared/data), checkpoints
# (/shared/checkpoints, rank 0 writes, the coordinator verifies) and served models
# (/shared/models). Needs a ReadWriteMany class (NFS, CephFS, a cloud file store).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: noctua-shared
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 200Gi
