# Example overlay: own namespace, pinned image from a registry, the dashboard origin allowed
# through CORS, a larger autoscaling range. Copy it per environment.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: crusher
resources:
  - ../../base
images:
  - name: crusher-cycle
    newName: registry.example.com/plant/crusher-cycle
    newTag: 0.1.0
configMapGenerator:
  - name: crusher-cycle-config
    behavior: merge
    literals:
      - CRUSHER_CORS_ORIGINS=https://dashboard.plant.example
patches:
  - target:
      kind: HorizontalPodAutoscaler
      name: crusher-cycle
    patch: |-
      - op: replace
        path: /spec/maxReplicas
        value: 20
      - op: replace
        path: /spec/minReplicas
        value: 3
