# crusher-cycle base: Deployment, Service, HorizontalPodAutoscaler, PodDisruptionBudget and
# the configuration (env vars through a generated ConfigMap; a change rolls the pods).
# Render: kubectl kustomize deploy/base     Apply: kubectl apply -k deploy/overlays/production
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/name: crusher-cycle
      app.kubernetes.io/component: api
    includeSelectors: true
resources:
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - pdb.yaml
configMapGenerator:
  - name: crusher-cycle-config
    envs:
      - config.env
images:
  - name: crusher-cycle
    newTag: 0.1.0
