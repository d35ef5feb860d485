# Example overlay: the production overlay with API keys required on the analysis routes
# (component ../../components/api-keys; the Secret is created out of band, see there).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../production
components:
  - ../../components/api-keys
