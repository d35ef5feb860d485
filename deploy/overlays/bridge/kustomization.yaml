# The live twin unattended: `crusher-cycle bridge` between the plant's MQTT broker and its
# dashboards (docs/OPERATIONS.md, "Bridge (MQTT)"). One Deployment of one pod per measured stream
# (a second would answer every chunk twice), its stream's configuration (stream.json: design and
# chamber, as the WebSocket's first message; add `css_limit` in m for the hours to the limit)
# from a generated ConfigMap, the broker's password from the Secret crusher-bridge-mqtt (key
# `password`, optional), metrics on port 9100 for deploy/dashboards/bridge.json.
# Render: kubectl kustomize deploy/overlays/bridge    Apply: kubectl apply -k deploy/overlays/bridge
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: crusher
labels:
  - pairs:
      app.kubernetes.io/name: crusher-cycle
      app.kubernetes.io/component: bridge
    includeSelectors: true
resources:
  - deployment.yaml
configMapGenerator:
  - name: crusher-bridge-stream
    files:
      - stream.json
images:
  - name: crusher-cycle
    newTag: 0.1.0
