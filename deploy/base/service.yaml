apiVersion: v1
kind: Service
metadata:
  name: crusher-cycle
spec:
  type: ClusterIP
  selector: {}
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
