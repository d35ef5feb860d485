# API keys (docs/OPERATIONS.md "API keys"): mounts the Secret `crusher-cycle-api-keys` (key
# `keys`: one API key a line) read-only and points CRUSHER_API_KEYS_FILE at it. The server
# re-reads the file every 30 s, so a rotated Secret takes effect without a restart.
# Create the Secret out of band, never in git:
#   kubectl create secret generic crusher-cycle-api-keys --from-file=keys=./api-keys.txt
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
patches:
  - target:
      kind: Deployment
      name: crusher-cycle
    patch: |-
      - op: add
        path: /spec/template/spec/volumes
        value:
          - name: api-keys
            secret:
              secretName: crusher-cycle-api-keys
              defaultMode: 0440
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts
        value:
          - name: api-keys
            mountPath: /etc/crusher-cycle/api-keys
            readOnly: true
      - op: add
        path: /spec/template/spec/containers/0/env
        value:
          - name: CRUSHER_API_KEYS_FILE
            value: /etc/crusher-cycle/api-keys/keys
