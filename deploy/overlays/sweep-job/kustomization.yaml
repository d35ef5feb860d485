# A design study across the cluster: an Indexed Job whose pod `i` runs
# `crusher-cycle sweep --shard i/N` over the sweep file from a ConfigMap (sweep.json here, the
# body of POST /v1/sweep). Each pod prints its points as NDJSON on stdout; collect the logs and
# join them with `crusher-cycle sweep --merge` (docs/OPERATIONS.md, "Sweeps across a cluster").
# Shards: change `completions`, `parallelism` and SWEEP_SHARDS together (patch below).
# Render: kubectl kustomize deploy/overlays/sweep-job    Run: kubectl apply -k deploy/overlays/sweep-job
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: crusher
labels:
  - pairs:
      app.kubernetes.io/name: crusher-cycle
      app.kubernetes.io/component: sweep
    includeSelectors: false
resources:
  - job.yaml
configMapGenerator:
  - name: crusher-sweep-input
    files:
      - sweep.json
images:
  - name: crusher-cycle
    newName: registry.example.com/plant/crusher-cycle
    newTag: 0.1.0
patches:
  - target:
      kind: Job
      name: crusher-sweep
    patch: |-
      - op: replace
        path: /spec/completions
        value: 4
      - op: replace
        path: /spec/parallelism
        value: 4
      - op: replace
        path: /spec/template/spec/containers/0/env/1/value
        value: "4"
