# The long-running part of a Noctua cluster: the coordinator (state + shared storage), the
# localizer service, their configuration, the role tokens and the TLS material. Apply it first:
#   deploy/k8s/make-token.sh && deploy/k8s/make-certs.sh && kubectl apply -k deploy/k8s/base
# Workers are a separate kustomization (../training), applied once a job is submitted.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: noctua
labels:
  - pairs:
      app.kubernetes.io/part-of: noctua
resources:
  - namespace.yaml
  - storage.yaml
  - coordinator.yaml
  - localizer.yaml
configMapGenerator:
  - name: noctua-config
    files:
      - config.json
secretGenerator:
  # One token per role (docs/distributed.md, "Security"), made by ../make-token.sh (32 random
  # bytes, hex each) and never committed; each pod mounts only the keys its role needs.
  - name: noctua-token
    files:
      - token=secrets/token
      - worker-token=secrets/worker-token
      - localize-token=secrets/localize-token
      - admin-token=secrets/admin-token
  # Mutual TLS (../make-certs.sh): the cluster CA and each pod's certificate; the CA key and
  # the operators' and robots' client certificate stay out of the cluster.
  - name: noctua-tls
    files:
      - ca.crt=secrets/tls/ca.crt
      - coordinator.crt=secrets/tls/coordinator.crt
      - coordinator.key=secrets/tls/coordinator.key
      - localizer.crt=secrets/tls/localizer.crt
      - localizer.key=secrets/tls/localizer.key
      - worker.crt=secrets/tls/worker.crt
      - worker.key=secrets/tls/worker.key
generatorOptions:
  # Stable names: the training kustomization refers to them from another build.
  disableNameSuffixHash: true
images:
  - name: noctua-cpu
    newName: registry.example.com/noctua/noctua-cpu
    newTag: "0.1.0"
