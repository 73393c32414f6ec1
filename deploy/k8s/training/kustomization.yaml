# The training workers: an indexed Job of data-parallel ranks, one GPU each. Apply it once a
# job is submitted to the coordinator (docs/deploy.md, step 5); the Job completes when the
# training job succeeds. Uses the base's Secret, ConfigMap and volumes by name.
#   kubectl apply -k deploy/k8s/training
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: noctua
labels:
  - pairs:
      app.kubernetes.io/part-of: noctua
resources:
  - workers.yaml
configMapGenerator:
  # job: the coordinator's job id (noctua job submit prints it); empty: the oldest job that
  # needs workers.
  - name: noctua-training
    literals:
      - job=
images:
  - name: noctua-gpu
    newName: registry.example.com/noctua/noctua-gpu
    newTag: "0.1.0"
