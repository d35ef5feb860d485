apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: crusher-cycle
spec:
  minAvailable: 1
  selector:
    matchLabels: {}
